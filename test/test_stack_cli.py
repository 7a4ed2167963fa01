"""gp3 stack's report of a run (the launcher stood in for): node_events and lost in --json, a
line per loss on stderr, exit code 1 when the run lost something it was asked for, 0 otherwise."""

from __future__ import annotations

import json

import pytest

from gp3_ros.cli.main import main
from gp3_ros.nodes.launcher import StackResult

EVENTS = [{"node": "recorder_node", "event": "exited", "pid": 7, "exit_code": None,
           "signal": "SIGKILL", "respawn": True, "sim_time_s": 3.2,
           "wall_time": "2026-12-21T23:00:00.000+00:00", "run_time_s": 9.0}]


@pytest.mark.parametrize("lost,code", [([], 0), (["the recording r.mcap misses a span: x"], 1)])
def test_node_events_and_losses_reach_the_json_and_the_exit_code(monkeypatch, capsys, tmp_path,
                                                                  lost, code):
    import gp3_ros.nodes.launcher as launcher

    def fake_run_stack(run_dir, **kw):
        assert kw["compose"] is False and kw["record"] == tmp_path / "r.mcap"
        return StackResult([], [1.0], 5, {}, run_dir, 0, False, list(EVENTS), list(lost), 5, 0)

    monkeypatch.setattr(launcher, "run_stack", fake_run_stack)
    rc = main(["stack", "--routes", "1", "--record", str(tmp_path / "r.mcap"), "--run-dir",
               str(tmp_path / "run"), "--json"])
    out, err = capsys.readouterr()
    got = json.loads(out)
    assert rc == code and got["node_events"] == EVENTS and got["lost"] == lost
    assert (got["steps"], got["commands"], got["deadline_misses"]) == (5, 5, 0)
    assert ("INCOMPLETE" in err) == bool(lost) and ("gp3 stack: lost: " in err) == bool(lost)


def test_recording_options_reach_the_recorder_and_bad_combinations_are_one_line(
        monkeypatch, capsys, tmp_path):
    """``ros2 bag record``'s options of gp3 stack become the recorder node's parameters for the
    run; an option without --record, splitting into a single file, or a foreign suffix is a
    one-line error (exit 2) before anything starts."""
    import gp3_ros.nodes.launcher as launcher

    seen = {}

    def fake_run_stack(run_dir, **kw):
        seen.update(kw)
        return StackResult([], [1.0], 5, {}, run_dir, 0, False, [], [], 5, 0)

    monkeypatch.setattr(launcher, "run_stack", fake_run_stack)
    bag = tmp_path / "bag"
    assert main(["stack", "--routes", "1", "--record", str(bag), "--run-dir",
                 str(tmp_path / "run"), "--compression", "lz4", "--topics", "/gp3/.*", "/tf",
                 "--exclude", "/gp3/bev.*", "--max-bag-size", "1000000",
                 "--max-bag-duration", "30"]) == 0
    assert seen["record"] == bag and seen["overrides"] == {"recorder_node": {
        "compression": "lz4", "topics": ["/gp3/.*", "/tf"], "exclude": "/gp3/bev.*",
        "max_bag_size": 1000000, "max_bag_duration": 30.0}}
    seen.clear()
    assert main(["stack", "--routes", "1", "--run-dir", str(tmp_path / "run")]) == 0
    assert seen["overrides"] is None  # nothing asked: the shipped recorder settings
    capsys.readouterr()
    for args, says in ((["--compression", "none"], "--compression needs --record"),
                       (["--record", str(tmp_path / "r.mcap"), "--max-bag-size", "10"],
                        "needs a bag directory"),
                       (["--record", str(tmp_path / "r.db3")], "must be a .mcap file or a bag")):
        seen.clear()
        assert main(["stack", "--routes", "1", "--run-dir", str(tmp_path / "run"), *args]) == 2
        err = capsys.readouterr().err
        assert says in err and len(err.strip().splitlines()) == 1 and not seen, err
