"""The one episode loop (gp3_ros.core.episodes) on a scripted world: seeds, resets, the routes
each step ended, what the agent perceives and when the condition layer is asked."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

from gp3_ros.core.episodes import EpisodeLoop, run_episodes


class ScriptedWorld:
    """Episode ``seed`` lasts ``seed % 10 + 2`` steps; a route ends every second step."""

    def __init__(self) -> None:
        self.calls = []
        self.route_logs = []

    def reset(self, seed):
        self.calls.append(("reset", seed))
        self.seed, self.t, self.route_logs = seed, 0, []
        return ("state", seed, 0)

    def step(self, action):
        self.calls.append(("step", action))
        self.t += 1
        if self.t % 2 == 0:
            self.route_logs.append(("route", self.seed, self.t))
        done = self.t >= self.seed % 10 + 2
        return SimpleNamespace(state=("state", self.seed, self.t), terminated=done,
                               truncated=False, info={"t": self.t})


class Layer:
    def __init__(self) -> None:
        self.calls = []

    def on_reset(self, world, state, seed):
        self.calls.append(("on_reset", seed))
        return ("seen",) + state[1:]

    def before_step(self, world):
        self.calls.append(("before_step", world.t))

    def perceive(self, state):
        self.calls.append(("perceive", state[2]))
        return ("seen",) + state[1:]


class Agent:
    def __init__(self) -> None:
        self.calls = []

    def reset(self, state):
        self.calls.append(("reset", state))

    def act(self, state, info):
        self.calls.append(("act", state, dict(info)))
        return len(self.calls)


def test_episodes_back_to_back_with_their_routes_and_the_layer_in_between():
    world, layer, agent = ScriptedWorld(), Layer(), Agent()
    events = list(itertools.islice(run_episodes(world, agent, [1, 2], layer), 100))
    # seed 1: reset + 3 steps; seed 2: reset + 4 steps; then the seeds are used up
    assert [(e.seed, e.episode, e.step, e.is_reset, e.done) for e in events] == [
        (1, 0, 0, True, False), (1, 0, 1, False, False), (1, 0, 2, False, False),
        (1, 0, 3, False, True),
        (2, 1, 0, True, False), (2, 1, 1, False, False), (2, 1, 2, False, False),
        (2, 1, 3, False, False), (2, 1, 4, False, True)]
    assert [e.routes for e in events if e.routes] == [
        [("route", 1, 2)], [("route", 2, 2)], [("route", 2, 4)]]
    assert events[0].state == ("state", 1, 0) and events[0].perceived == ("seen", 1, 0)
    assert all(e.seconds >= 0.0 for e in events)
    # the agent sees the layer's view, the previous step's info, and is reset per episode
    assert agent.calls[:3] == [("reset", ("seen", 1, 0)), ("act", ("seen", 1, 0), {}),
                               ("act", ("seen", 1, 1), {"t": 1})]
    assert [c for c in agent.calls if c[0] == "reset"] == [("reset", ("seen", 1, 0)),
                                                         ("reset", ("seen", 2, 0))]
    # the layer: before every step, perceive after every step but an episode's last
    assert layer.calls[:7] == [("on_reset", 1), ("before_step", 0), ("perceive", 1),
                               ("before_step", 1), ("perceive", 2), ("before_step", 2),
                               ("on_reset", 2)]


def test_a_caller_that_stops_leaves_the_layer_unasked():
    world, layer, agent = ScriptedWorld(), Layer(), Agent()
    for ev in run_episodes(world, agent, itertools.count(5), layer):
        if ev.routes:
            break
    assert ev.step == 2 and not ev.done and world.calls[-1][0] == "step"
    assert layer.calls[-1] == ("before_step", 1)  # no perceive of the state nobody acts on
    assert ev.perceived is None


def test_a_loop_stepped_by_its_caller():
    world = ScriptedWorld()
    loop = EpisodeLoop(world)  # no layer: the agent sees the state as it is
    ev = loop.reset(0)
    assert ev.is_reset and ev.perceived == ("state", 0, 0)
    a, b = loop.step(0.5), loop.step(0.25)
    assert (a.routes, b.routes, b.done) == ([], [("route", 0, 2)], True)
    assert loop.perceive(b) == ("state", 0, 2) and world.calls[1:] == [("step", 0.5),
                                                                     ("step", 0.25)]
    assert loop.reset(3).episode == 1 and loop.step(0.0).routes == []
