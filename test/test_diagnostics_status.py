"""Diagnostics by the ROS conventions: a status per node at 1 Hz (of the stamps it handles) and
one at each transition, counters in the key-values, never one per step (no DDS, stamps given)."""

from __future__ import annotations

from gp3_ros.nodes.status import StatusReporter

STEP = 100_000_000  # ns, one 0.1 s step


def recorder():
    out = []
    counters = {"steps": 0}
    rep = StatusReporter(lambda level, msg, ns, values: out.append((level, msg, ns, values)),
                         1.0, lambda: dict(counters))
    return rep, out, counters


def test_one_periodic_status_per_second_of_stamps_whatever_the_step_rate():
    rep, out, counters = recorder()
    for i in range(1000):  # 100 s of 0.1 s steps
        counters["steps"] = i
        rep.tick(i * STEP)
    assert len(out) == 99  # one per full second after the first stamp
    assert [o[2] for o in out[:2]] == [10 * STEP, 20 * STEP]
    assert out[-1][3]["steps"] == 990 and all(o[0] == "ok" for o in out)
    rep.tick(5 * STEP)  # an older stamp (another node's late message) adds nothing
    assert len(out) == 99


def test_transitions_are_published_at_once_and_only_when_the_state_changes():
    rep, out, counters = recorder()
    transitions = 0
    for i in range(600):  # 60 s; the fallback flaps every 10 s; 200 steps on it
        rep.tick(i * STEP)
        on = (i // 100) % 2 == 1
        transitions += rep.set_state("warn" if on else "ok",
                                     "constant-velocity fallback" if on else "driving", i * STEP)
    assert transitions == 6  # driving (from "starting"), then 5 flips
    assert len(out) == 59 + 6  # never one per fallback step (300 of them)
    fallback = [o for o in out if o[1] == "constant-velocity fallback"]
    assert fallback[0][2] == 100 * STEP and fallback[0][0] == "warn"  # at once, on its step


def test_rejected_inputs_are_counted_with_a_status_for_each_new_reason_of_a_period():
    rep, out, _ = recorder()
    rep.tick(0)
    for i in range(1, 50):  # 5 s, every step a bad ego state and a bad objects table
        rep.tick(i * STEP)
        rep.rejected_input("ego state", "non-finite x")
        rep.rejected_input("objects", "unknown object class 9")
    firsts = [o for o in out if o[1].startswith("rejected ")]
    periodic = [o for o in out if not o[1].startswith("rejected ")]
    assert len(periodic) == 4 and len(firsts) == 2 * 5  # first of each kind, each period
    assert all(o[0] == "warn" and "ego state: non-finite x" in o[1] and
               "objects: unknown object class 9" in o[1] for o in periodic)
    assert periodic[-1][3]["rejected"] == 78 and rep.rejected == 98  # the last one at 4.0 s


def test_many_distinct_reasons_are_capped_per_period():
    from gp3_ros.nodes.status import MAX_REJECT_STATUSES

    rep, out, _ = recorder()
    rep.tick(0)
    for i in range(100):  # a reason that names a value: new every step
        rep.rejected_input("objects", f"speed {i} out of range")
    assert len(out) == MAX_REJECT_STATUSES and rep.rejected == 100
    rep.tick(10 * STEP)
    assert len(out) == MAX_REJECT_STATUSES + 1 and out[-1][0] == "warn"
    rep.rejected_input("objects", "speed 0 out of range")
    assert len(out) == MAX_REJECT_STATUSES + 2  # a new period
