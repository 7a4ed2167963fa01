"""gp3 stack --compose: every node in one process and one executor (gp3_container) drives the
same lockstep run, recorded, with its exit supervised like a node's."""

from __future__ import annotations

from pathlib import Path

import pytest

from gp3_ros.nodes import contract as C
from gp3_ros.nodes.launcher import CONTAINER, run_stack, tail
from ros_helpers import make_policy, read_bag, ros_env, stamp


@pytest.mark.slow  # starts the stack (about 30 s on 2 busy cores)
def test_composed_stack_drives_in_lockstep_and_records_every_topic(tmp_path: Path):
    policy = make_policy(tmp_path / "p.pt", "graph")
    rec = tmp_path / "c.mcap"
    steps = 30
    result = run_stack(tmp_path / "run", policy=str(policy), town="town01", seed=3,
                       max_steps=steps, record=rec, env=ros_env(), timeout_s=400,
                       compose=True, overrides={"planner_node": {"prediction_wait_s": 20.0,
                                                                 "input_timeout_s": 30.0}})
    assert result.bridge_exit == 0, tail(tmp_path / "run" / f"{CONTAINER}.log")
    assert list(result.usage) == [CONTAINER] and result.usage[CONTAINER]["exit_code"] == 0
    assert result.steps == steps and result.commands == steps and result.lost == []
    bag = read_bag(rec)
    assert set(bag) == {t.name for t in C.TOPICS}
    states = {stamp(m) for _, m in bag[C.EGO_STATE.name]}
    assert len(states) == steps
    assert {stamp(m) for _, m in bag[C.COMMAND.name]} >= states  # one command per step
    assert len(bag[C.PREDICTIONS.name]) == (steps + 3) // 4
