"""gp3 evaluate end to end on a tiny suite: valid JSON and a report, exact reproduction from the
seed, a run killed midway and restarted equal to one run through; conditions applied in SUMO."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

TINY = """
seeds: 2
workers: 1
leaderboard:
  towns: [town01]
  routes: 2
  density: empty
"""


def gp3(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", *args], capture_output=True,
                          text=True, timeout=timeout, env=dict(os.environ))


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("tiny")
    (d / "evaluation.yaml").write_text(TINY)
    return d


def evaluate(tiny, out, *extra, timeout=300):
    return gp3("evaluate", "--suite", "leaderboard", "--config", str(tiny / "evaluation.yaml"),
               "--agent", "autopilot", "--agent", "random", "--density", "empty",
               "--out", str(out), "--json", *extra, timeout=timeout)


def route_files(out):
    """The finished route files of a results folder (not a write in flight: the atomic write's
    temporary file is hidden, ``.seed1.json.XXXX.tmp.json``, and a kill can leave one behind)."""
    return [p for p in (out / "routes").rglob("*.json") if not p.name.startswith(".")]


def routes_of(summary):
    return sorted((json.dumps(r, sort_keys=True) for r in summary["routes"]))


@pytest.fixture(scope="module")
def one_run(tiny):
    p = evaluate(tiny, tiny / "run1")
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


@pytest.mark.slow
def test_tiny_suite_writes_json_and_a_report(tiny, one_run):
    s = one_run
    assert s["suite"] == "leaderboard" and s["complete"] and s["n_routes_done"] == 8
    assert s["agents"] == ["autopilot", "random"] and s["seeds"] == 2
    cells = {c["agent"]: c for c in s["cells"]}
    for c in cells.values():
        assert c["town"] == "town01" and c["n_routes"] == 4 and c["n_seeds"] == 2
        for k in ("success_rate", "driving_score", "route_completion", "penalty_factor",
                  "end_reach", "collision_vehicle_per_km", "lights_passed"):
            assert k in c["aggregate"] and k in c["std"]
    assert cells["random"]["aggregate"]["success_rate"] == 0.0
    assert cells["autopilot"]["aggregate"]["success_rate"] > 0.0
    stored = json.loads((tiny / "run1" / "summary.json").read_text())
    assert routes_of(stored) == routes_of(s)
    files = sorted(route_files(tiny / "run1"))
    assert len(files) == 8
    r = gp3("report", str(tiny / "run1"), "--out", str(tiny / "report"), "--all-agents", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    text = (tiny / "report" / "report.md").read_text()
    assert "### Leaderboard" in text and "| autopilot |" in text and "| random |" in text
    assert (tiny / "report" / "leaderboard_success_rate.png").read_bytes()[:4] == b"\x89PNG"
    got = {c["agent"]: c["aggregate"]["driving_score"]
           for c in out["suites"]["leaderboard"]["cells"]}
    assert got == pytest.approx({a: c["aggregate"]["driving_score"] for a, c in cells.items()})


@pytest.mark.slow
def test_same_seed_reproduces_exactly_and_a_rerun_drives_nothing(tiny, one_run):
    p = evaluate(tiny, tiny / "run2", "--workers", "2")
    assert p.returncode == 0, p.stderr
    again = json.loads(p.stdout)
    assert routes_of(again) == routes_of(one_run)  # other worker count, same routes
    p = evaluate(tiny, tiny / "run2")
    s = json.loads(p.stdout)
    assert s["routes_driven"] == 0 and s["routes_reused"] == 8
    assert routes_of(s) == routes_of(one_run)


@pytest.mark.slow
def test_killed_midway_and_restarted_equals_one_run(tiny, one_run):
    out = tiny / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "gp3_ros.cli.main", "evaluate", "--suite",
                             "leaderboard", "--config", str(tiny / "evaluation.yaml"), "--agent",
                             "autopilot", "--agent", "random", "--density", "empty", "--out",
                             str(out), "--workers", "1", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if len(route_files(out)) >= 2:
                break
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)  # no chance to clean up
    finally:
        proc.wait(timeout=30)
    done = len(route_files(out))
    assert 2 <= done < 8, "the run finished before it could be killed"
    assert not (out / "summary.json").exists()
    p = evaluate(tiny, out)
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert s["routes_reused"] == done and s["routes_driven"] == 8 - done
    assert routes_of(s) == routes_of(one_run)


@pytest.mark.slow
@pytest.mark.parametrize("workers", ["1", "2"])
def test_interrupt_prints_the_finished_routes(tiny, workers):
    out = tiny / f"interrupted{workers}"
    cfg = tiny / "long.yaml"
    cfg.write_text(TINY.replace("routes: 2", "routes: 400"))
    proc = subprocess.Popen([sys.executable, "-m", "gp3_ros.cli.main", "evaluate", "--suite",
                             "leaderboard", "--config", str(cfg), "--agent", "random",
                             "--density", "empty", "--out", str(out), "--json", "--workers",
                             workers],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if len(route_files(out)) >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    s = json.loads(stdout)
    assert s["interrupted"] and not s["complete"]
    assert s["n_routes_done"] >= 3 and len(s["routes"]) == s["n_routes_done"]
    assert s["n_routes_done"] == len(route_files(out))
    assert "interrupted" in stderr.splitlines()[-1]


@pytest.mark.parametrize("args, fragment", [
    (["--suite", "weather"], "--suite: invalid choice"),
    (["--suite", "leaderboard", "--agent", "pilot"], "--agent: invalid choice"),
    (["--suite", "leaderboard", "--routes", "0"], "--routes: 0 must be >= 1"),
    (["--suite", "leaderboard", "--seed", "-5"], "--seed: -5 must be >= 0"),
    (["--suite", "leaderboard", "--workers", "0"], "--workers: 0 must be >= 1"),
    (["--suite", "leaderboard", "--workers", "100000"], "--workers: 100000 must be <= 256"),
    (["--suite", "leaderboard", "--seeds", "-5"], "--seeds: -5 must be >= 1"),
    (["--suite", "leaderboard", "--seed", "3000000000"],
     "--seed: 3000000000 must be <= 2000000000"),
    (["--suite", "leaderboard", "--condition", "fog"], "'fog'"),
    (["--suite", "leaderboard", "--towns", "atlantis"], "'atlantis'"),
    (["--suite", "leaderboard", "--agent", "gp3", "--checkpoint", "/nonexistent/x.pt"],
     "/nonexistent/x.pt"),
    (["--suite", "leaderboard", "--agent", "follower", "--checkpoint", "/nonexistent/x.pt"],
     "exactly one learned agent"),
    (["--suite", "nocrash", "--condition", "nominal"], "condition groups"),
    (["--suite", "nocrash", "--routes-file", "/nonexistent/u.rou.xml"], "nocrash"),
    (["--suite", "leaderboard", "--towns", "town01", "--routes-file", "/nonexistent/u.rou.xml"],
     "--routes-file /nonexistent/u.rou.xml: no such file"),
    (["--suite", "leaderboard", "--routes-file", "/nonexistent/u.rou.xml", "--density", "dense"],
     "exclude each other"),
])
@pytest.mark.slow
def test_bad_input_is_one_line_exit_2(tmp_path, args, fragment):
    p = gp3("evaluate", *args, "--out", str(tmp_path / "out"))
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and fragment in lines[0], p.stderr
    assert not (tmp_path / "out").exists()


def test_a_missing_shipped_model_is_named_before_anything_runs(tmp_path, monkeypatch):
    """A shipped model absent from the installed share: one error naming it and its path."""
    import gp3_ros.policy.checkpoint as ckpt
    from gp3_ros.cli.evaluate import resolve_agents
    from gp3_ros.core.errors import InputError

    monkeypatch.setattr(ckpt, "share_dir", lambda: tmp_path)
    with pytest.raises(InputError, match="the shipped model 'gp3-cv' is not installed"):
        resolve_agents(["follower", "gp3-cv"], None)
    with pytest.raises(InputError, match="is not installed"):
        ckpt.load_policy("gp3-cv")


@pytest.mark.slow
def test_conditions_act_in_sumo():
    """Jaywalkers cross the road ahead of the ego; background drivers get the condition's
    parameters; the ego's grip binds the bicycle model."""
    import dataclasses

    from gp3_ros.evaluation.conditions import JAYWALKER_PREFIX, ConditionLayer
    from gp3_ros.evaluation.config import Condition
    from gp3_ros.world.sumo_session import EGO_TYPE
    from gp3_ros.world.world import DrivingWorld, load_world_config

    cond = Condition(jaywalker_interval_s=1.0, driver_sigma=0.9, driver_tau_s=2.0,
                     ego_max_decel=2.0)
    layer = ConditionLayer(cond, "test")
    cfg = layer.world_config(dataclasses.replace(load_world_config(), max_episode_steps=10**9))
    world = DrivingWorld(cfg, "town01", "regular", 0)
    try:
        state = world.reset(seed=4)
        layer.on_reset(world, state, 4)
        vt = world.session.ts.vehicletype
        bg = [t for t in vt.getIDList() if t != EGO_TYPE and vt.getVehicleClass(t) == "passenger"]
        assert bg and all(vt.getImperfection(t) == pytest.approx(0.9) for t in bg)
        assert all(vt.getTau(t) == pytest.approx(2.0) for t in bg)
        assert vt.getImperfection(EGO_TYPE) != pytest.approx(0.9)
        track = []
        for _ in range(60):  # the ego stands; a jaywalker starts within 1 s and walks
            layer.before_step(world)
            r = world.step(np.array([0.0, 0.0]))
            ts = world.session.ts
            names = [p for p in ts.person.getIDList() if p.startswith(JAYWALKER_PREFIX)]
            if names:
                track.append(np.array(ts.person.getPosition(names[0])))
        assert len(track) > 20 and layer.active_jaywalkers >= 1
        # track[0]: where SUMO inserted it; from then on it walks a straight line at 1.3 m/s
        steps = np.hypot(*np.diff(np.array(track[1:]), axis=0).T)
        assert steps == pytest.approx(np.full(len(steps), 0.13), abs=1e-6)
        ego_ids = set(r.state.pedestrians.ids.tolist())
        jw = world.session.ids.lookup(f"{JAYWALKER_PREFIX}0")
        assert jw in ego_ids  # the world reads it as every other pedestrian
        # Full brake from 10 m/s on the icy ego: 2 m/s^2 plus drag and rolling resistance.
        m, e = world.model, cfg.ego
        m.reset(*m.center, m.yaw, 10.0)
        world.step(np.array([-1.0, 0.0]))
        assert 10.0 - m.v == pytest.approx(0.1 * (2.0 + e.drag * 100.0 + e.rolling))
    finally:
        world.close()


@pytest.mark.slow
def test_a_user_network_runs_the_same_protocol(tmp_path):
    from netgen import signalised_grid

    net = signalised_grid(tmp_path)
    p = gp3("evaluate", "--suite", "leaderboard", "--net", str(net), "--agent", "autopilot",
            "--density", "empty", "--routes", "2", "--seeds", "1", "--workers", "1",
            "--out", str(tmp_path / "out"), "--json")
    assert p.returncode == 0, p.stderr
    s = json.loads(p.stdout)
    assert len(s["cells"]) == 1 and s["n_routes_done"] == 2
    cell = s["cells"][0]
    assert cell["town"] not in ("town01", "town02") and s["routes"][0]["net"] == str(net)
    assert cell["aggregate"]["route_completion"] > 0.0


@pytest.mark.slow
def test_a_routes_file_replaces_the_demand_and_a_changed_file_drives_again(tmp_path):
    from netgen import signalised_grid
    from test_world_route_files import GOOD

    net = signalised_grid(tmp_path)
    rou = tmp_path / "user.rou.xml"
    rou.write_text(GOOD)

    def run():
        p = gp3("evaluate", "--suite", "leaderboard", "--net", str(net), "--routes-file",
                str(rou), "--agent", "autopilot", "--routes", "2", "--seeds", "1",
                "--workers", "1", "--out", str(tmp_path / "out"), "--json")
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout)

    s = run()
    assert s["n_routes_done"] == 2 and s["routes_driven"] == 2
    assert s["route_files"] == [str(rou.resolve())] and s["route_files_hash"]
    assert {r["density"] for r in s["routes"]} == {"routes-file"}
    assert s["cells"][0]["aggregate"]["route_completion"] > 0.0
    again = run()
    assert again["routes_driven"] == 0 and again["routes_reused"] == 2
    assert routes_of(again) == routes_of(s)
    rou.write_text(GOOD.replace('period="6"', 'period="4"'))  # another demand: drive again
    changed = run()
    assert changed["routes_driven"] == 2 and changed["routes_reused"] == 0
    assert changed["route_files_hash"] != s["route_files_hash"]


def _worker_pids(pid: int) -> list[int]:
    """The evaluation's route workers among ``pid``'s children: the processes multiprocessing
    spawned with ``spawn_main``, not its resource tracker (also a child)."""
    with open(f"/proc/{pid}/task/{pid}/children") as f:
        children = [int(c) for c in f.read().split()]
    workers = []
    for c in children:
        try:
            with open(f"/proc/{c}/cmdline", "rb") as f:
                cmdline = f.read().replace(b"\0", b" ")
        except FileNotFoundError:
            continue
        if b"spawn_main" in cmdline:
            workers.append(c)
    return workers


@pytest.mark.slow
def test_a_dead_worker_fails_only_its_route(tiny):
    """libsumo can segfault: a worker killed mid-route costs that route and nothing else; the
    next run drives it again and completes the suite."""
    out = tiny / "dead_worker"
    cfg = tiny / "many.yaml"
    cfg.write_text(TINY.replace("routes: 2", "routes: 30").replace("seeds: 2", "seeds: 1"))
    args = [sys.executable, "-m", "gp3_ros.cli.main", "evaluate", "--suite", "leaderboard",
            "--config", str(cfg), "--agent", "random", "--density", "empty", "--out", str(out),
            "--workers", "2", "--json"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    workers = []
    while time.monotonic() < deadline and proc.poll() is None and not workers:
        if len(route_files(out)) >= 2:  # workers are driving routes
            workers = _worker_pids(proc.pid)
        time.sleep(0.05)
    assert workers, "no route worker to kill"
    os.kill(workers[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=240)
    s = json.loads(stdout)
    assert proc.returncode == 1, stderr
    assert len(s["failed"]) == 1, s["failed"]
    assert "worker process died (exit code -9" in s["failed"][0]["error"]
    assert s["n_routes_done"] == 29 and not s["complete"]
    p = subprocess.run(args, capture_output=True, text=True, timeout=240)
    assert p.returncode == 0, p.stderr
    again = json.loads(p.stdout)
    assert again["complete"] and again["routes_driven"] == 1 and again["routes_reused"] == 29
