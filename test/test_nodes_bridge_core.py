"""The bridge's logic without DDS: the start-up gate, lockstep and realtime stepping, episodes
back to back with stamps that only grow, the stop after the routes (a stand-in world)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from gp3_ros.nodes.bridge_core import STEP_NS, BridgeLoop, StartupGate
from gp3_ros.nodes.sim_clock import SimClockWriter, read_sim_clock


@pytest.fixture(autouse=True)
def plain_metrics(monkeypatch):
    import gp3_ros.metrics.driving as driving

    monkeypatch.setattr(driving, "route_metrics", lambda rec: {"completion": rec.completion})


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Route:
    def __init__(self, n):
        self.n = n

    def to_record(self, town):
        return SimpleNamespace(to_dict=lambda: {"town": town, "route": self.n},
                               end_reason="arrived", completion=1.0)


class World:
    """Episodes of 3 steps; every episode's clock starts at 0 (as SUMO's does)."""

    def __init__(self):
        self.steps = 0
        self.route_logs = []
        self.actions = []
        self.seeds = []

    def reset(self, seed):
        self.seeds.append(seed)
        self.steps = 0
        self.route_logs = []  # as DrivingWorld's: the routes of the current episode
        return SimpleNamespace(time=0.0)

    def step(self, action):
        self.actions.append(tuple(action))
        self.steps += 1
        done = self.steps == 3
        if done:
            self.route_logs.append(Route(len(self.seeds)))
        return SimpleNamespace(state=SimpleNamespace(time=self.steps * 0.1), terminated=done,
                               truncated=False)


class Builder:
    def reset(self):
        pass

    def update(self, state):
        pass


def params(tmp_path, **kw):
    base = dict(mode="lockstep", seed=10, routes=2, max_steps=0, command_timeout_s=5.0,
                routes_out=str(tmp_path / "routes.json"), density="regular")
    base.update(kw)
    return SimpleNamespace(**base)


def make(tmp_path, **kw):
    sent, ended, clock = [], [], Clock()
    world = World()
    loop = BridgeLoop(world, Builder(), params(tmp_path, **kw), "t", lambda st, step, ep, ns:
                      sent.append((step, ep, ns)), lambda rec, m, ns: ended.append(ns), clock,
                      SimClockWriter(tmp_path / "clock"))
    return loop, world, sent, ended, clock


def test_lockstep_advances_on_the_command_of_the_current_step_only(tmp_path):
    loop, world, sent, ended, clock = make(tmp_path)
    loop.start()
    assert sent == [(0, 0, 0)] and world.seeds == [10]
    loop.on_command(np.array([0.5, 0.0]), STEP_NS)  # another step's command: ignored
    assert world.actions == []
    clock.t = 0.02
    loop.on_command(np.array([0.5, 0.1]), 0)
    assert world.actions == [(0.5, 0.1)] and sent[-1] == (1, 0, STEP_NS)
    while not loop.done:
        loop.on_command(np.array([0.2, 0.0]), loop.waiting_ns)
    stamps = [ns for *_, ns in sent]
    # stamps continue across episodes (the terminal state takes one: 3 is never published)
    assert stamps == sorted(set(stamps)) == [i * STEP_NS for i in (0, 1, 2, 4, 5, 6)]
    assert [(s, e) for s, e, _ in sent] == [(0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1)]
    assert world.seeds == [10, 11] and len(ended) == 2 and loop.commands == 6
    assert loop.latencies_ms[0] == 20.0
    out = json.loads((tmp_path / "routes.json").read_text())
    assert out["steps"] == 6 and len(out["routes"]) == 2 and out["commands"] == 6
    assert read_sim_clock(tmp_path / "clock") == (6 * STEP_NS, 5)


def test_realtime_steps_on_ticks_and_counts_deadline_misses(tmp_path):
    loop, world, sent, ended, clock = make(tmp_path, mode="realtime", routes=0, max_steps=4)
    loop.start()
    loop.realtime_tick()  # no command yet: a safe stop, a miss
    assert world.actions == [(-1.0, 0.0)] and loop.deadline_misses == 1
    loop.on_command(np.array([0.3, 0.0]), loop.waiting_ns)
    loop.realtime_tick()  # its own command came in time
    loop.on_command(np.array([0.4, 0.0]), 0)  # a late one: becomes the latest, no latency
    loop.realtime_tick()
    loop.realtime_tick()
    assert world.actions[1:] == [(0.3, 0.0), (0.4, 0.0), (0.4, 0.0)]
    assert loop.done and loop.deadline_misses == 3 and loop.commands == 1


def test_the_gate_opens_when_the_matches_and_publishers_hold_for_the_settle_time():
    matched, pubs = {"/a": 0}, {"/b": 0}
    gate = StartupGate({"/a": 2}, {"/b": 1}, 0.5, 10.0, now=0.0)

    def unmatched(wanted):
        return {t: f"{matched[t]}/{n} matched" for t, n in wanted.items() if matched[t] < n}

    count_pubs = pubs.__getitem__
    assert gate.check(unmatched, count_pubs, 1.0) == "wait"
    matched["/a"] = 2
    assert gate.check(unmatched, count_pubs, 1.5) == "wait"  # no publisher of /b yet
    pubs["/b"] = 1
    assert gate.check(unmatched, count_pubs, 2.0) == "wait"
    assert gate.check(unmatched, count_pubs, 2.6) == "go"
    matched["/a"] = 1
    assert gate.check(unmatched, count_pubs, 11.0) == "timeout"
    assert gate.missing(unmatched, count_pubs) == {"/a": "1/2 matched"}
