"""The paired comparison (agents against a reference on the same routes) and the comparison suite,
without SUMO: hand-computed paired differences, their standard error and ratio; routes only one
agent drove or an episode cap cut are no pairs; the suite's jobs are the same routes for every
agent."""

import math

import pytest

from gp3_ros.evaluation.config import load_evaluation_config, resolve_net_path
from gp3_ros.evaluation.suites import Venue, build_jobs
from gp3_ros.evaluation.summary import paired_comparison, summarize
from gp3_ros.metrics.driving import RouteRecord, route_metrics

AGENTS = [("imitation", "imitation", ""), ("gp3", "gp3", ""), ("follower", "follower", "")]


@pytest.fixture(scope="module")
def cfg():
    return load_evaluation_config()


def rec(completion, collided=False, end_reason=""):
    from gp3_ros.rules.infractions import Infraction

    infr = [Infraction("collision_vehicle", 1.0, 0.0, 0.0, "x").to_dict()] if collided else []
    r = RouteRecord(1000.0, 1000.0 * completion, completion, infr)
    if end_reason:
        r.end_reason = end_reason
    return r


def route(agent, seed, r, town="town01", density="regular"):
    return {"agent": agent, "town": town, "density": density, "condition": "nominal",
            "episode_seed": seed, "record": r.to_dict(), "metrics": route_metrics(r)}


def test_paired_difference_standard_error_and_ratio_by_hand():
    routes = [route("imitation", 0, rec(0.5)), route("gp3", 0, rec(1.0)),
              route("imitation", 1, rec(1.0)), route("gp3", 1, rec(1.0)),
              # gp3 collides at the end (completion 1, penalty 0.6: DS 0.6, no success)
              route("imitation", 2, rec(1.0, collided=True)), route("gp3", 2, rec(1.0, True)),
              route("gp3", 3, rec(1.0))]  # no reference route: not a pair
    p = paired_comparison(routes, "imitation")
    g = p["agents"]["gp3"]
    assert p["reference"] == "imitation" and g["n_pairs"] == 3 and g["unpaired"] == 1
    # success: gp3 [1, 1, 0], imitation [0, 1, 0] -> d = [1, 0, 0]
    s = g["success"]
    se = math.sqrt(((2 / 3) ** 2 + 2 * (1 / 3) ** 2) / 2) / math.sqrt(3)
    assert s["mean_diff"] == pytest.approx(1 / 3) and s["se"] == pytest.approx(se)
    assert s["diff_over_se"] == pytest.approx((1 / 3) / se)
    assert s["agent_mean"] == pytest.approx(2 / 3) and s["reference_mean"] == pytest.approx(1 / 3)
    # driving score: gp3 [1, 1, 0.6], imitation [0.5, 1, 0.6] -> d = [0.5, 0, 0]
    d = g["driving_score"]
    assert d["mean_diff"] == pytest.approx(0.5 / 3)
    assert d["se"] == pytest.approx(math.sqrt(((1 / 3) ** 2 + 2 * (1 / 6) ** 2) / 2)
                                    / math.sqrt(3))
    assert "imitation" not in p["agents"]


def test_pairs_are_per_route_and_per_venue_and_skip_unjudged_routes():
    routes = [route("imitation", 0, rec(1.0)), route("gp3", 0, rec(0.0)),
              route("imitation", 0, rec(0.0), town="town02"),
              route("gp3", 0, rec(1.0), town="town02"),  # same seed, other town: other route
              route("imitation", 1, rec(1.0)), route("gp3", 1, rec(0.2, end_reason="episode_limit"))]
    g = paired_comparison(routes, "imitation")["agents"]["gp3"]
    assert g["n_pairs"] == 2 and g["unpaired"] == 0
    assert g["success"]["mean_diff"] == pytest.approx(0.0)  # -1 on town01, +1 on town02
    by = {(v["town"], v["density"]): v for v in g["by_venue"]}
    assert by["town01", "regular"]["success"]["mean_diff"] == -1.0
    assert by["town02", "regular"]["success"]["mean_diff"] == 1.0
    assert by["town01", "regular"]["n_pairs"] == 1
    assert by["town01", "regular"]["success"]["se"] is None  # one pair: no standard error
    # no variation in the differences: SE 0, no ratio (JSON has no infinity)
    same = [route("imitation", 0, rec(1.0)), route("gp3", 0, rec(1.0)),
            route("imitation", 1, rec(1.0)), route("gp3", 1, rec(1.0))]
    s = paired_comparison(same, "imitation")["agents"]["gp3"]["success"]
    assert s["se"] == 0.0 and s["diff_over_se"] is None


def test_comparison_suite_drives_the_same_routes_for_every_agent(cfg):
    net = Venue("mynet-0123abcd", "/x/mynet.net.xml")
    jobs = build_jobs("comparison", cfg, AGENTS, nets=[net])
    s = cfg.comparison
    per_agent = len(s.towns) * len(s.densities) * s.routes + s.net_routes
    assert per_agent >= 100 and len(jobs) == len(AGENTS) * per_agent
    routes_of = {a: sorted((j.town, j.net, j.density, j.condition, j.episode_seed)
                           for j in jobs if j.agent == a) for a, _, _ in AGENTS}
    assert routes_of["gp3"] == routes_of["imitation"] == routes_of["follower"]
    assert {(j.town, j.density) for j in jobs} == (
        {(t, d) for t in s.towns for d in s.densities} | {(net.town, s.net_density)})
    assert sum(j.net == net.net for j in jobs if j.agent == "gp3") == s.net_routes
    assert len({j.key for j in jobs}) == len(jobs)
    small = build_jobs("comparison", cfg, AGENTS[:1], towns=[Venue("town02")], routes=2,
                       density="dense", nets=[])
    assert [(j.town, j.density, j.episode_seed) for j in small] == [("town02", "dense", 0),
                                                                    ("town02", "dense", 1)]


def test_summary_carries_the_paired_comparison_and_the_cost(cfg):
    jobs = build_jobs("comparison", cfg, AGENTS[:2], towns=[Venue("town01")], routes=2, nets=[],
                      density="regular")
    results = {}
    for j in jobs:
        r = rec(1.0 if (j.agent == "gp3" or j.route_index == 0) else 0.5)
        results[j.key] = {"record": r.to_dict(), "metrics": route_metrics(r), "drive_s": 2.0}
    s = summarize("comparison", jobs, results, cfg.condition_set, reference="imitation")
    g = s["paired"]["agents"]["gp3"]
    assert g["n_pairs"] == 2 and g["success"]["mean_diff"] == pytest.approx(0.5)
    assert s["seconds_per_route"] == {"imitation": {"mean_s": 2.0, "n_routes": 2},
                                      "gp3": {"mean_s": 2.0, "n_routes": 2}}
    assert "paired" not in summarize("comparison", jobs, results, cfg.condition_set)


def test_configured_net_paths_resolve_sumo_home(tmp_path, monkeypatch):
    from gp3_ros.world.sumo_tools import sumo_home

    assert resolve_net_path("${SUMO_HOME}/a.net.xml") == (sumo_home() / "a.net.xml").resolve()
    monkeypatch.chdir(tmp_path)
    assert resolve_net_path("b.net.xml") == tmp_path / "b.net.xml"


@pytest.mark.parametrize("args, message", [
    (["--agent", "gp3", "--agent", "follower", "--reference", "autopilot"],
     "--reference 'autopilot' is not one of the agents driven (gp3, follower)"),
    (["--agent", "follower", "--ray-address", "auto"],
     "--ray-address 'auto' needs --backend ray"),
    (["--agent", "follower", "--backend", "ray", "--ray-address", "127.0.0.1:1"],
     "--ray-address '127.0.0.1:1': cannot connect"),
    (["--agent", "follower", "--backend", "ray", "--ray-address", "head-without-port"],
     "--ray-address 'head-without-port': expected host:port"),
])
def test_bad_reference_or_ray_address_is_a_one_line_error(tmp_path, args, message):
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", "evaluate", "--suite",
                        "comparison", "--out", str(tmp_path / "out"), *args],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and message in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "out").exists()
