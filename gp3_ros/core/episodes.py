"""The one episode loop: back-to-back episodes of a :class:`~gp3_ros.world.world.DrivingWorld`
driven by an agent, with an optional condition layer between them.

Every caller that drives episodes uses it: ``gp3 drive``, the evaluation runner, ``gp3
collect``, ``gp3 render`` and the ``env`` / ``observation`` benchmarks iterate
:func:`run_episodes`; a caller that gets its actions from elsewhere (the ROS bridge, in lockstep
with the planner) steps an :class:`EpisodeLoop` itself. One episode: ``world.reset(seed)``, the
layer's ``on_reset`` (what the agent perceives), ``agent.reset``; each step: the layer's
``before_step``, ``world.step(agent.act(perceived, info))``, the routes that ended at that step,
then, if the episode goes on, the layer's ``perceive`` of the new state (never after the last
step a caller asked for, so a layer's random stream is what it was when each caller had its own
loop). Duck-typed (world, layer and agent are not imported): pure Python.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Iterator


class PlainConditions:
    """No condition layer: the agent perceives the world state as it is."""

    def on_reset(self, world, state, episode_seed: int):
        return state

    def before_step(self, world) -> None:
        pass

    def perceive(self, state):
        return state


@dataclass
class EpisodeEvent:
    """One reset (``result is None``) or one step of :func:`run_episodes` / :class:`EpisodeLoop`.

    ``state``: the world's true state (after the step, or the reset state); ``perceived``: what
    the agent sees of it (the condition layer's; the reset's only, for a step it is filled in
    when the episode goes on); ``routes``: the world's route logs that ended at this step;
    ``done``: the episode ended (terminated or truncated); ``seconds``: the time of
    ``world.reset`` / ``world.step`` alone (what the benchmarks time)."""

    seed: int
    episode: int  # 0-based count of the episodes begun by this loop
    step: int  # steps of this episode so far (0 at the reset)
    state: Any
    result: Any = None  # the world's StepResult (None at a reset)
    routes: list = field(default_factory=list)
    done: bool = False
    seconds: float = 0.0
    perceived: Any = None

    @property
    def is_reset(self) -> bool:
        return self.result is None


class EpisodeLoop:
    """Reset and step one world through episodes (the caller supplies each action)."""

    def __init__(self, world, layer=None) -> None:
        self.world = world
        self.layer = layer if layer is not None else PlainConditions()
        self.episodes = 0
        self._seed = 0
        self._steps = 0
        self._taken = 0  # route logs of the episode already reported

    def reset(self, seed: int) -> EpisodeEvent:
        """A new episode with ``seed``: its reset event (``perceived`` is the agent's view)."""
        t = time.perf_counter()
        state = self.world.reset(seed=seed)
        dt = time.perf_counter() - t
        perceived = self.layer.on_reset(self.world, state, seed)
        self._seed, self._steps, self._taken = seed, 0, 0
        self.episodes += 1
        return EpisodeEvent(seed, self.episodes - 1, 0, state, seconds=dt, perceived=perceived)

    def step(self, action) -> EpisodeEvent:
        """One world step with ``action``: its event (``perceived`` left to :meth:`perceive`)."""
        self.layer.before_step(self.world)
        t = time.perf_counter()
        r = self.world.step(action)
        dt = time.perf_counter() - t
        logs = self.world.route_logs
        routes, self._taken = list(logs[self._taken:]), len(logs)
        self._steps += 1
        return EpisodeEvent(self._seed, self.episodes - 1, self._steps, r.state, r, routes,
                            bool(r.terminated or r.truncated), dt)

    def perceive(self, event: EpisodeEvent):
        """What the agent perceives of ``event``'s state (the condition layer's view)."""
        event.perceived = self.layer.perceive(event.state)
        return event.perceived


def run_episodes(world, agent, seeds: Iterable[int], layer=None) -> Iterator[EpisodeEvent]:
    """Drive ``agent`` through one episode per seed of ``seeds`` (an endless iterable is fine:
    stop iterating when done), yielding each reset and each step (:class:`EpisodeEvent`).

    ``agent``: ``reset(state)`` and ``act(state, info) -> action``; ``layer``: a
    ``ConditionLayer`` (``gp3_ros.evaluation.conditions``) or None."""
    loop = EpisodeLoop(world, layer)
    for seed in seeds:
        ev = loop.reset(seed)
        perceived = ev.perceived
        agent.reset(perceived)
        yield ev
        info: dict = {}
        while True:
            ev = loop.step(agent.act(perceived, info))
            info = ev.result.info
            yield ev
            if ev.done:
                break
            perceived = loop.perceive(ev)
