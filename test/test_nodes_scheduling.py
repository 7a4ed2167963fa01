"""How the stack's nodes are scheduled: ``realtime_priority`` (SCHED_FIFO for every thread of a
node, or a one-line reason where the system refuses) and ``nice`` (which must reach the node's
session where the kernel groups the CPU by session, autogroup)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gp3_ros.nodes import common
from gp3_ros.nodes.launcher import _child_setup, scheduler_name
from gp3_ros.nodes.settings import node_defaults

linux_only = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="Linux scheduler")


def _policies(pid: int) -> dict[int, tuple[int, int]]:
    """tid -> (policy, rt_priority) of every thread of ``pid``, from /proc."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        f = stat[stat.rindex(")") + 2:].split()
        out[int(tid)] = (int(f[38]), int(f[37]))
    return out


@linux_only
def test_realtime_priority_reaches_every_thread_of_the_process():
    """In a child process with a second thread running: every thread SCHED_FIFO at the priority;
    or, where the system refuses, a reason and the threads left as they were."""
    code = textwrap.dedent("""
        import os, threading, time
        from gp3_ros.nodes.common import apply_realtime
        stop = threading.Event()
        t = threading.Thread(target=stop.wait); t.start()
        print(apply_realtime(7), flush=True)
        input()  # the parent reads /proc meanwhile
        stop.set(); t.join()
    """)
    child = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True)
    try:
        got = child.stdout.readline().strip()
        threads = _policies(child.pid)
    finally:
        child.communicate("\n", timeout=30)
    assert len(threads) >= 2
    if got.startswith("other ("):  # not permitted here: said, and nothing changed
        assert all(p == os.SCHED_OTHER for p, _ in threads.values())
        pytest.skip(f"SCHED_FIFO not permitted here: {got}")
    assert got == "fifo 7"
    assert {tid: v for tid, v in threads.items() if v != (os.SCHED_FIFO, 7)} == {}, threads


def test_refused_realtime_is_a_reason_not_an_error(monkeypatch):
    calls = []

    def refuse(tid, policy, param):
        calls.append(tid)
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse, raising=False)
    got = common.apply_realtime(10)
    assert got.startswith("other (Operation not permitted") and "CAP_SYS_NICE" in got
    assert calls  # it tried
    calls.clear()
    assert common.apply_realtime(0) == "other" and calls == []  # 0: left alone


def test_the_critical_path_runs_above_the_recorder_by_default():
    prio = {n: node_defaults(n).realtime_priority for n in
            ("sim_bridge_node", "trajectory_prediction_node", "future_mask_node",
             "planner_node", "recorder_node")}
    assert prio.pop("recorder_node") < min(prio.values())
    assert min(prio.values()) > 0


def test_scheduler_names_of_proc_stat():
    assert scheduler_name(os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0), 10) == "fifo 10"
    assert scheduler_name(getattr(os, "SCHED_RR", 2), 3) == "rr 3"
    assert scheduler_name(0, 0) == "other"


@pytest.mark.skipif(not Path("/proc/self/autogroup").exists(), reason="no kernel autogroup")
def test_a_nodes_nice_reaches_its_session():
    """Started as the launcher starts a node (a session of its own): the session's nice is the
    node's, so that it yields to the other sessions too."""
    child = subprocess.Popen([sys.executable, "-c", "input()"], stdin=subprocess.PIPE,
                             start_new_session=True, preexec_fn=_child_setup(7), text=True)
    try:
        group = Path(f"/proc/{child.pid}/autogroup").read_text()
        nice = os.getpriority(os.PRIO_PROCESS, child.pid)
    finally:
        child.communicate("\n", timeout=30)
    assert nice == 7
    assert group.split()[-1] == "7", group

