"""Evaluation suites without SUMO: job layout, every suite's aggregation against hand-computed
figures, the report tables, and the perception part of the conditions."""

import dataclasses
import math

import numpy as np
import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.core.state import AgentArray, EgoState, StopLines, WorldState
from gp3_ros.evaluation.conditions import ConditionLayer
from gp3_ros.evaluation.config import Condition, load_evaluation_config
from gp3_ros.evaluation.suites import Venue, build_jobs
from gp3_ros.evaluation.summary import summarize
from gp3_ros.metrics.driving import RouteRecord, route_metrics
from gp3_ros.rules.infractions import Infraction

AGENTS = [("autopilot", "autopilot", "")]


@pytest.fixture(scope="module")
def cfg():
    return load_evaluation_config()


def rec(completion, infractions=(), length=1000.0, driven=None, **kw):
    infr = [Infraction(k, 1.0, 0.0, 0.0, "x").to_dict() for k in infractions]
    return RouteRecord(length, length * completion if driven is None else driven, completion,
                       infr, **kw)


def results_for(jobs, records):
    """Route results as the runner writes them, one hand-made record per job."""
    out = {}
    for j, r in zip(jobs, records):
        out[j.key] = {"job": j.to_dict(), "record": r.to_dict(), "metrics": route_metrics(r)}
    return out


def test_jobs_share_routes_across_agents_and_conditions(cfg):
    jobs = build_jobs("conditions", cfg, AGENTS + [("follower", "follower", "")], base_seed=7,
                      towns=[Venue("town01")], routes=3, seeds=2)
    assert len(jobs) == 2 * 2 * len(cfg.condition_set) * 3
    expect = sorted(7 + k * cfg.seed_stride + i for k in range(2) for i in range(3))
    for a, c in {(j.agent, j.condition) for j in jobs}:
        got = sorted(j.episode_seed for j in jobs if j.agent == a and j.condition == c)
        assert got == expect
    assert len({j.key for j in jobs}) == len(jobs)  # every route has its own result file


def test_nocrash_cycles_the_group_conditions(cfg):
    jobs = build_jobs("nocrash", cfg, AGENTS, routes=3, seeds=2)
    train = cfg.group("training")
    new = cfg.group("new")
    cell = [j for j in jobs if j.town_role == "new" and j.density == "dense" and j.group == "new"]
    # counted over the seeds: 2 seeds x 3 routes reach all four conditions of the group
    assert [j.condition for j in cell] == [new[i % 4] for i in range(6)]
    assert [(j.seed_index, j.route_index) for j in cell][3] == (1, 0)
    assert cell[0].town == cfg.nocrash.new_town
    cell = [j for j in jobs if j.town_role == "train" and j.density == "empty"
            and j.group == "training"]
    assert [j.condition for j in cell] == [train[i % 4] for i in range(6)]
    assert len(jobs) == 2 * 3 * 2 * 6
    with pytest.raises(InputError, match="training and a new town"):
        build_jobs("nocrash", cfg, AGENTS, towns=[Venue("town01")])
    with pytest.raises(InputError, match="suite 'weather'"):
        build_jobs("weather", cfg, AGENTS)


def test_leaderboard_aggregation_mean_and_std_over_seeds(cfg):
    jobs = build_jobs("leaderboard", cfg, AGENTS, towns=[Venue("town01"), Venue("town02")],
                      routes=2, seeds=2)
    t1 = [j for j in jobs if j.town == "town01"]
    assert [(j.seed_index, j.route_index) for j in t1] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    by_job = {
        # seed 0: a clean route; a vehicle collision half-way (P 0.6, DS 0.3)
        t1[0].key: rec(1.0, lights_met=4, lights_passed=4),
        t1[1].key: rec(0.5, ["collision_vehicle"], lights_met=2, lights_passed=2,
                       vehicle_halts=2),
        # seed 1: completed through a red light (success, DS 0.7); completed but hit a walker
        t1[2].key: rec(1.0, ["red_light"], lights_met=3, lights_passed=2),
        t1[3].key: rec(1.0, ["collision_pedestrian", "stop_sign"], lights_met=1,
                       lights_passed=1),
    }
    t2 = [j for j in jobs if j.town == "town02"]
    for j in t2:
        by_job[j.key] = rec(0.25, ["collision_layout"], length=400.0)
    results = {}
    for j in jobs:
        results.update(results_for([j], [by_job[j.key]]))
    s = summarize("leaderboard", jobs, results, cfg.condition_set)
    assert s["complete"] and s["n_routes_done"] == 8 and s["seeds"] == 2
    c1 = next(c for c in s["cells"] if c["town"] == "town01")
    a, sd = c1["aggregate"], c1["std"]
    assert c1["n_seeds"] == 2 and a["n_routes"] == 4
    assert a["success_rate"] == pytest.approx(0.5) and sd["success_rate"] == pytest.approx(0.0)
    # DS per seed: (1 + 0.3) / 2 = 0.65 and (0.7 + 0.5 * 0.8) / 2 = 0.55
    assert a["driving_score"] == pytest.approx(0.60)
    assert sd["driving_score"] == pytest.approx(0.10 / math.sqrt(2))
    assert a["penalty_factor"] == pytest.approx(((1 + 0.6) / 2 + (0.7 + 0.4) / 2) / 2)
    assert a["end_reach"] == pytest.approx((0.5 + 1.0) / 2)
    assert a["route_completion"] == pytest.approx((0.75 + 1.0) / 2)
    # per km: seed 0 drove 1.5 km with one vehicle crash, seed 1 2.0 km with one walker crash
    assert a["collision_vehicle_per_km"] == pytest.approx((1 / 1.5 + 0) / 2)
    assert sd["collision_vehicle_per_km"] == pytest.approx((1 / 1.5) / math.sqrt(2))
    assert a["collision_pedestrian_per_km"] == pytest.approx((0 + 1 / 2.0) / 2)
    assert a["km_driven"] == pytest.approx(3.5)  # a total
    assert a["vehicle_halts"] == pytest.approx((1.0 + 0.0) / 2)
    assert a["lights_met"] == pytest.approx((3.0 + 2.0) / 2)
    assert a["lights_passed"] == pytest.approx((3.0 + 1.5) / 2)
    c2 = next(c for c in s["cells"] if c["town"] == "town02")
    assert c2["aggregate"]["success_rate"] == 0.0
    assert c2["aggregate"]["driving_score"] == pytest.approx(0.25 * 0.65)
    assert c2["aggregate"]["collision_layout_per_km"] == pytest.approx(1 / 0.1)
    assert c2["std"]["driving_score"] == pytest.approx(0.0)


def test_conditions_and_nocrash_cells(cfg):
    jobs = build_jobs("conditions", cfg, AGENTS, towns=[Venue("town01")], routes=2, seeds=1,
                      conditions=["nominal", "jaywalkers"])
    records = [rec(1.0), rec(1.0), rec(0.4, ["collision_pedestrian"]), rec(1.0)]
    s = summarize("conditions", jobs, results_for(jobs, records), cfg.condition_set)
    cells = {c["condition"]: c for c in s["cells"]}
    assert cells["nominal"]["aggregate"]["success_rate"] == 1.0
    assert cells["nominal"]["group"] == "training" and cells["jaywalkers"]["group"] == "new"
    assert cells["jaywalkers"]["aggregate"]["success_rate"] == pytest.approx(0.5)
    assert cells["jaywalkers"]["aggregate"]["driving_score"] == pytest.approx((0.2 + 1) / 2)
    assert s["conditions"]["jaywalkers"]["group"] == "new"

    jobs = build_jobs("nocrash", cfg, AGENTS, routes=4, seeds=2, density="dense")
    records = [rec(1.0) if j.group == "training" else rec(0.5, ["collision_vehicle"])
               if j.route_index == 0 and j.seed_index == 0 else rec(1.0) for j in jobs]
    s = summarize("nocrash", jobs, results_for(jobs, records), cfg.condition_set)
    assert len(s["cells"]) == 4  # (train, new town) x (training, new conditions)
    for c in s["cells"]:
        assert c["n_routes"] == 8 and c["n_seeds"] == 2 and c["density"] == "dense"
        if c["group"] == "training":
            assert c["aggregate"]["success_rate"] == 1.0
        else:  # seed 0: 3/4, seed 1: 4/4
            assert c["aggregate"]["success_rate"] == pytest.approx(0.875)
            assert c["std"]["success_rate"] == pytest.approx(0.25 / math.sqrt(2))


def test_partial_results_and_report_tables(cfg, tmp_path):
    from gp3_ros.evaluation.report import write_report
    from gp3_ros.core.files import write_json_atomic

    jobs = build_jobs("leaderboard", cfg, AGENTS + [("random", "random", "")],
                      towns=[Venue("town01")], routes=2, seeds=2)
    done = [j for j in jobs if not (j.agent == "random" and j.seed_index == 1)]
    records = [rec(1.0) if j.agent == "autopilot" else rec(0.1, ["route_deviation"])
               for j in done]
    s = summarize("leaderboard", jobs, results_for(done, records), cfg.condition_set)
    assert not s["complete"] and s["n_routes_done"] == 6 and s["n_routes"] == 8
    rand = next(c for c in s["cells"] if c["agent"] == "random")
    assert rand["n_seeds"] == 1 and rand["n_routes_planned"] == 4
    write_json_atomic(tmp_path / "lb" / "summary.json", s)
    out = write_report([tmp_path / "lb"], tmp_path / "rep", agents=["*"])
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "| agent | town01 SR % | town01 DS |" in text
    assert "| autopilot | 100.0 ± 0.0 | 1.00 ± 0.00 |" in text
    assert "| random | 0.0 | 0.10 |" in text  # one seed: no std
    assert "| Score Route | 0.100 |" in text
    png = tmp_path / "rep" / "leaderboard_success_rate.png"
    assert out["figures"] == [str(png)] and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from gp3_ros.core.files import default_file_mode as file_mode

    for f in (png, tmp_path / "rep" / "report.md", tmp_path / "lb" / "summary.json"):
        assert f.stat().st_mode & 0o777 == file_mode(), f  # as open() makes them, not 0600
    with pytest.raises(InputError, match="no evaluation summary"):
        write_report([tmp_path / "nothing"], tmp_path / "rep2")


def test_other_traffic_never_mixes_into_a_cell_and_gets_its_own_column(cfg, tmp_path):
    """A user network driven in generated and in the user's own demand (--routes-file): two
    cells, two report columns, merged from two summaries."""
    from gp3_ros.evaluation.report import write_report
    from gp3_ros.core.files import write_json_atomic

    net = [Venue("grid-1", "/x/grid.net.xml")]
    gen = build_jobs("leaderboard", cfg, AGENTS, towns=net, routes=2, seeds=2)
    own = build_jobs("leaderboard", cfg, AGENTS, towns=net, routes=2, seeds=2,
                     density="routes-file")
    assert {j.key for j in gen}.isdisjoint(j.key for j in own)
    for name, jobs, recs in (("gen", gen, [rec(1.0)] * 4),
                             ("own", own, [rec(0.5, ["collision_vehicle"])] * 4)):
        write_json_atomic(tmp_path / name / "summary.json",
                          summarize("leaderboard", jobs, results_for(jobs, recs),
                                    cfg.condition_set))
    both = summarize("leaderboard", gen + own, {**results_for(gen, [rec(1.0)] * 4),
                                                **results_for(own, [rec(0.5)] * 4)},
                     cfg.condition_set)
    assert sorted((c["density"], c["n_routes"]) for c in both["cells"]) == [
        ("regular", 4), ("routes-file", 4)]
    write_report([tmp_path / "gen", tmp_path / "own"], tmp_path / "rep")
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "| agent | grid-1 SR % | grid-1 DS | grid-1 (routes-file) SR % |" in text
    assert "| autopilot | 100.0 ± 0.0 | 1.00 ± 0.00 | 0.0 ± 0.0 | 0.30 ± 0.00 |" in text


def test_a_route_of_another_model_or_demand_file_is_driven_again(cfg, tmp_path):
    """A finished route is reused only under the same configuration hash and, for a learned
    agent, the same model file (a new shipped gp3.pt must re-drive the routes of gp3)."""
    from gp3_ros.evaluation.runner import ROUTES_DIR, RunSettings, load_existing, \
        write_json_atomic

    jobs = build_jobs("leaderboard", cfg, [("gp3", "gp3", ""), ("follower", "follower", "")],
                      towns=[Venue("town01")], routes=1, seeds=1)

    def settings(models, route_files=()):
        return RunSettings.load(tmp_path, conditions=["nominal"], model_hashes=models,
                                route_files=route_files)

    old = settings({"gp3": "aaaa"})
    for j, r in results_for(jobs, [rec(1.0), rec(1.0)]).items():
        agent = r["job"]["agent"]
        write_json_atomic(tmp_path / ROUTES_DIR / j,
                          {**r, "config_hash": old.hashes["nominal"],
                           "model_hash": old.model_hashes.get(agent, "")})
    assert len(load_existing(jobs, old)[0]) == 2
    done, stale = load_existing(jobs, settings({"gp3": "bbbb"}))
    assert [d["job"]["agent"] for d in done.values()] == ["follower"] and stale == 1
    rou = tmp_path / "u.rou.xml"
    rou.write_text("<routes/>")
    other = settings({"gp3": "aaaa"}, [rou])
    assert other.hashes["nominal"] != old.hashes["nominal"]
    assert load_existing(jobs, other) == ({}, 2)


# ---------------------------------------------------------------------------- conditions
def state_with(n_veh: int, x0: float = 0.0, t: float = 0.0) -> WorldState:
    ids = np.arange(n_veh, dtype=np.int64)
    xy = np.stack([np.full(n_veh, x0), np.arange(n_veh, dtype=float)], axis=1)
    veh = AgentArray(ids, xy, np.zeros(n_veh), np.full(n_veh, 5.0), np.full(n_veh, 4.5),
                     np.full(n_veh, 1.8))
    ego = EgoState(x0, -10.0, 0.0, 3.0, 3.0, 0.0, 0.0, 0.0, 0.0)
    lights = StopLines(np.zeros((1, 2, 2)), np.array([int(x0) % 3], np.int8))
    return WorldState(t, "t", ego, veh, AgentArray.empty(), lights, StopLines.empty())


def test_latency_delays_others_but_not_the_ego():
    layer = ConditionLayer(Condition(latency_steps=2))
    seen = [layer.perceive(state_with(3, x0=float(k), t=0.1 * k)) for k in range(5)]
    assert [float(s.vehicles.xy[0, 0]) for s in seen] == [0.0, 0.0, 0.0, 1.0, 2.0]
    assert [int(s.lights.state[0]) for s in seen] == [0, 0, 0, 1, 2]
    assert [s.ego.x for s in seen] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert seen[4].time == pytest.approx(0.4)


def test_noise_and_dropouts_are_seeded_and_sized():
    cond = Condition(position_noise_m=0.5, yaw_noise_deg=10.0, speed_noise_mps=1.0,
                     dropout_prob=0.2)
    truth = state_with(4000)

    def perceived(seed):
        layer = ConditionLayer(cond)
        layer.rng = np.random.default_rng([seed, 0x6770])
        return layer.perceive(truth).vehicles

    a, b, c = perceived(1), perceived(1), perceived(2)
    assert np.array_equal(a.xy, b.xy) and np.array_equal(a.ids, b.ids)
    assert not np.array_equal(a.ids, c.ids)
    assert len(a) / 4000 == pytest.approx(0.8, abs=0.03)
    dx = a.xy - truth.vehicles.xy[a.ids]
    assert dx.std() == pytest.approx(0.5, rel=0.06)
    assert np.degrees(a.yaw).std() == pytest.approx(10.0, rel=0.06)
    assert (a.speed >= 0).all() and a.speed.mean() == pytest.approx(5.0, abs=0.1)
    assert truth.vehicles.xy[:, 0].max() == 0.0  # the truth is never modified


def test_nominal_passes_the_state_through_and_grip_overrides():
    from gp3_ros.world.world import load_world_config

    layer = ConditionLayer(Condition())
    s = state_with(2)
    assert layer.perceive(s) is s and not layer.perturbs_perception
    base = load_world_config()
    assert layer.world_config(base) is base
    icy = ConditionLayer(Condition(ego_max_accel=1.5, ego_max_decel=3.0)).world_config(base)
    assert (icy.ego.max_accel, icy.ego.max_decel) == (1.5, 3.0)
    assert dataclasses.replace(icy.ego, max_accel=base.ego.max_accel,
                               max_decel=base.ego.max_decel) == base.ego
    assert (base.ego.max_accel, base.ego.max_decel) != (1.5, 3.0)


def test_shipped_conditions_match_the_yaml_and_split_four_four(cfg):
    from gp3_ros.evaluation.config import DEFAULT_CONDITIONS

    assert cfg.condition_set == DEFAULT_CONDITIONS
    assert len(cfg.group("training")) == 4 and len(cfg.group("new")) == 4


def test_report_lays_out_nocrash_and_conditions_like_the_paper(cfg, tmp_path):
    from gp3_ros.evaluation.report import write_report
    from gp3_ros.core.files import write_json_atomic

    jobs = build_jobs("nocrash", cfg, AGENTS, routes=2, seeds=2, density="regular")
    recs = [rec(1.0, lights_met=4, lights_passed=4) if j.town_role == "train"
            else rec(0.5, ["collision_vehicle"]) for j in jobs]
    write_json_atomic(tmp_path / "nc" / "summary.json",
                      summarize("nocrash", jobs, results_for(jobs, recs), cfg.condition_set))
    jobs = build_jobs("conditions", cfg, AGENTS, routes=1, seeds=1)
    recs = [rec(1.0) if cfg.condition_set[j.condition].group == "training" else rec(0.2)
            for j in jobs]
    cond = summarize("conditions", jobs, results_for(jobs, recs), cfg.condition_set)
    (tmp_path / "cond.json").write_text(__import__("json").dumps(cond))
    out = write_report([tmp_path / "nc", tmp_path / "cond.json"], tmp_path / "rep")
    text = (tmp_path / "rep" / "report.md").read_text()
    assert ("| metric | town01 (train town), training conditions | town01 (train town), new "
            "conditions | town02 (new town), training conditions | town02 (new town), new "
            "conditions |") in text
    assert "| Success Rate (%) | 100.0 ± 0.0 | 100.0 ± 0.0 | 0.0 ± 0.0 | 0.0 ± 0.0 |" in text
    assert ("| agent | density | town01 training cond. | town01 new cond. | town02 training "
            "cond. | town02 new cond. |") in text  # the compact Table 3
    assert "| autopilot | regular | 100.0 ± 0.0 | 100.0 ± 0.0 | 0.0 ± 0.0 | 0.0 ± 0.0 |" in text
    assert "| Lights met (per route) | 4.00 ± 0.00 | 4.00 ± 0.00 | 0.00 ± 0.00 |" in text
    assert "| Vehicle crash (/km) | 0.000 ± 0.000 | 0.000 ± 0.000 | 2.000 ± 0.000 |" in text
    assert "| condition | group | town01 autopilot | town02 autopilot |" in text
    assert "| jaywalkers | new | 0.0 | 0.0 |" in text and "| wet_road | training | 100.0 |" in text
    assert [p.rsplit("/", 1)[-1] for p in out["figures"]] == ["nocrash_success_rate.png",
                                                               "conditions_success_rate.png"]


@pytest.mark.parametrize("text, fragment", [
    ("condition_set:\n  fog: {group: sunny}\n", "condition_set.fog.group = 'sunny'"),
    ("condition_set:\n  fog: {group: new, dropout_prob: 1.5}\n",
     "condition_set.fog.dropout_prob = 1.5 is out of range"),
    ("condition_set:\n  fog: {group: new}\n", "no condition of group 'training'"),
    ("seed_stride: 10\nnocrash: {routes: 11}\n", "exceeds seed_stride"),
    ("leaderboard: {condition: fog}\n", "leaderboard.condition = 'fog'"),
    ("conditions: {rutes: 3}\n", "conditions.rutes is not a known parameter"),
])
def test_bad_evaluation_config_is_one_line(tmp_path, text, fragment):
    from gp3_ros.core.errors import ConfigError

    f = tmp_path / "evaluation.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_evaluation_config(f)
    assert fragment in str(e.value) and "\n" not in str(e.value)


@pytest.mark.slow
def test_routes_are_driven_with_one_torch_thread_and_the_caller_gets_its_own_back():
    import os

    import torch

    from gp3_ros.evaluation.runner import one_torch_thread, restore_torch_threads

    torch.set_num_threads(2)
    env = os.environ.get("OMP_NUM_THREADS")
    saved = one_torch_thread()
    assert torch.get_num_threads() == 1 and os.environ["OMP_NUM_THREADS"] == "1"
    restore_torch_threads(saved)
    assert torch.get_num_threads() == 2 and os.environ.get("OMP_NUM_THREADS") == env
