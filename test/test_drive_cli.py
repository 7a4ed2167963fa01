"""``gp3 drive``: JSON output contract and one-line errors with exit code 2 on bad input."""

import json
import os
import subprocess
import sys

import pytest


def gp3(*args, timeout=300):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", *args], capture_output=True,
                          text=True, timeout=timeout, env=env)


@pytest.mark.slow
def test_drive_autopilot_json():
    p = gp3("drive", "--agent", "autopilot", "--density", "empty", "--routes", "2", "--seed",
            "1", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["town"] == "town01" and out["agent"] == "autopilot"
    assert out["density"] == "empty" and out["seed"] == 1
    assert len(out["routes"]) == 2
    agg = out["aggregate"]
    for key in ("success_rate", "driving_score", "route_completion", "end_reach",
                "penalty_factor", "collision_vehicle_per_km", "red_light_per_km"):
        assert key in agg
    assert 0.0 <= agg["success_rate"] <= 1.0
    r0 = out["routes"][0]
    assert {"route_completion", "driving_score", "success", "infractions"} <= set(r0)
    assert "Per-route driving metrics" in p.stderr  # the human table on stderr


@pytest.mark.slow
def test_drive_random_records_trajectories(tmp_path):
    p = gp3("drive", "--agent", "random", "--density", "regular", "--routes", "2", "--json",
            "--trajectories", str(tmp_path / "log"))
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert len(out["routes"]) == 2 and out["aggregate"]["success_rate"] == 0.0
    from gp3_ros.world.trajectory_log import list_trajectory_logs, load_trajectory_log

    dirs = list_trajectory_logs(tmp_path / "log")
    assert len(dirs) >= 2
    assert load_trajectory_log(dirs[0])["meta"]["town"] == "town01"


@pytest.mark.parametrize("args, what", [
    (["--town", "atlantis"], "atlantis"),
    (["--density", "crowded"], "crowded"),
    (["--routes", "0"], "--routes"),
    (["--net", "/nonexistent/x.net.xml"], "x.net.xml"),
])
def test_bad_input_is_one_line_exit_2(args, what):
    p = gp3("drive", *args)
    assert p.returncode == 2
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and what in lines[0] and "Traceback" not in p.stderr


@pytest.mark.slow
def test_malformed_net_and_bad_config(tmp_path):
    bad = tmp_path / "broken.net.xml"
    bad.write_text("<net><edge id='a' ")
    p = gp3("drive", "--net", str(bad))
    assert p.returncode == 2 and "broken.net.xml" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    cfg = tmp_path / "world.yaml"
    cfg.write_text("ego:\n  max_speed: 500\n")
    p = gp3("drive", "--config", str(cfg))
    assert p.returncode == 2 and "ego.max_speed = 500" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args, fragment", [
    (["--seed", "-5"], "--seed: -5 must be >= 0"),
    (["--routes", "-1"], "--routes: -1 must be >= 1"),
    (["--max-steps", "0"], "--max-steps: 0 must be >= 1"),
    (["--routes", "two"], "'two' is not an integer"),
    (["--agent", "pilot"], "--agent: invalid choice: 'pilot'"),
    (["--condition", "fog"], "--condition 'fog' is not known"),
    (["--agent", "follower", "--checkpoint", "x.pt"], "only for the learned agents"),
    (["--agent", "gp3", "--checkpoint", "/nonexistent/p.pt"], "/nonexistent/p.pt"),
])
@pytest.mark.slow
def test_flags_are_range_checked(args, fragment):
    p = gp3("drive", *args)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and fragment in lines[0], p.stderr
    assert p.stdout == ""


@pytest.mark.slow
def test_ctrl_c_prints_the_finished_routes(tmp_path):
    import signal
    import time

    logs = tmp_path / "trajectories"  # one directory appears per finished episode
    proc = subprocess.Popen([sys.executable, "-m", "gp3_ros.cli.main", "drive", "--agent",
                             "random", "--density", "empty", "--routes", "100000",
                             "--trajectories", str(logs), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline and not (
            logs.is_dir() and any(p.is_dir() and not p.name.startswith(".")
                                  for p in logs.iterdir())):
        time.sleep(0.05)  # wait until a route has ended
    assert proc.poll() is None, proc.communicate()[1]
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    out = json.loads(stdout)
    assert out["interrupted"] is True and len(out["routes"]) >= 1
    assert out["aggregate"]["n_routes"] == len(out["routes"])
    assert "Per-route driving metrics" in stderr and "interrupted" in stderr.splitlines()[-1]


@pytest.mark.slow
def test_an_error_in_a_later_route_keeps_the_finished_ones(monkeypatch, capsys):
    """The agent fails during the second route: the first is still printed, exit code 1."""
    import gp3_ros.agents as agents
    from gp3_ros.cli.main import build_parser

    real = agents.make_agent

    class Failing:
        def __init__(self, inner):
            self.inner, self.ego_driver, self.name = inner, inner.ego_driver, "failing"

        def reset(self, state):
            self.inner.reset(state)

        def act(self, state, info=None):
            if (info or {}).get("route_index", 0) >= 1:
                raise RuntimeError("planner crashed")
            return self.inner.act(state, info)

    monkeypatch.setattr(agents, "make_agent", lambda *a, **k: Failing(real(*a, **k)))
    args = build_parser().parse_args(["drive", "--agent", "autopilot", "--density", "empty",
                                      "--routes", "3", "--json", "--quiet"])
    assert args.func(args) == 1
    out = json.loads(capsys.readouterr().out)
    assert len(out["routes"]) == 1 and out["routes"][0]["end_reason"] == "arrived"
    assert out["error"] == "RuntimeError: planner crashed"


@pytest.mark.slow
def test_condition_changes_the_world_for_the_autopilot():
    p = gp3("drive", "--agent", "autopilot", "--density", "empty", "--routes", "1",
            "--seed", "1", "--condition", "jaywalkers", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    base = json.loads(gp3("drive", "--agent", "autopilot", "--density", "empty", "--routes",
                          "1", "--seed", "1", "--json").stdout)
    assert out["condition"] == "jaywalkers" and base["condition"] == "nominal"
    # SUMO's driver does not expect people mid-block: it hits one
    assert base["routes"][0]["end_reason"] == "arrived"
    assert out["routes"][0]["end_reason"] == "collision_pedestrian"
