"""``gp3 evaluate --backend ray``: the same routes give the same results as the local backend
(one local Ray instance, two short routes), and the route files are written by the driver."""

import json

import pytest

from gp3_ros.evaluation.config import load_evaluation_config
from gp3_ros.evaluation.runner import RunSettings, run_jobs
from gp3_ros.evaluation.suites import Venue, build_jobs


def compared(outcome):
    """What a route's outcome is (its timing aside), per job key."""
    return {k: json.dumps({"record": r["record"], "metrics": r["metrics"], "job": r["job"],
                           "config_hash": r["config_hash"]}, sort_keys=True)
            for k, r in outcome.results.items()}


@pytest.mark.slow
def test_ray_backend_gives_the_local_backends_results(tmp_path):
    pytest.importorskip("ray")
    from gp3_ros.evaluation.ray_runner import ray_executor

    cfg = load_evaluation_config()
    jobs = build_jobs("comparison", cfg, [("autopilot", "autopilot", ""),
                                          ("follower", "follower", "")],
                      towns=[Venue("town01")], routes=1, density="empty", nets=[])
    assert len(jobs) == 2
    conds = [cfg.comparison.condition]
    local = run_jobs(jobs, RunSettings.load(tmp_path / "local", conditions=conds), workers=1)
    on_ray = run_jobs(jobs, RunSettings.load(tmp_path / "ray", conditions=conds), workers=2,
                      execute=ray_executor(None))
    assert not local.failed and not on_ray.failed and on_ray.driven == 2
    assert compared(on_ray) == compared(local)
    for j in jobs:  # the driver wrote every route file, as the local workers do
        stored = json.loads((tmp_path / "ray" / "routes" / j.key).read_text())
        assert stored["record"] == local.results[j.key]["record"]
        assert stored["drive_s"] > 0
    # a rerun on Ray reuses the folder: nothing is driven again
    again = run_jobs(jobs, RunSettings.load(tmp_path / "ray", conditions=conds), workers=2,
                     execute=ray_executor(None))
    assert again.driven == 0 and again.reused == 2
