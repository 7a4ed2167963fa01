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
