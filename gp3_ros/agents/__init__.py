"""Who drives the ego: the registry every command, the evaluation suites and the planner node use.

``make_agent(name, ...)`` builds any of :data:`AGENT_NAMES`; :func:`agent_driver` says which
``ego_driver`` the world needs for it (known before the world exists). Privileged references
(``autopilot``: SUMO's driver; ``follower``: the route follower at v_assigned, our DAgger expert)
live in :mod:`gp3_ros.agents.autopilot`; the learned GP3Net policies in
:mod:`gp3_ros.agents.policy_agent` (imported lazily: it needs torch).
"""

from __future__ import annotations

from pathlib import Path

from gp3_ros.agents.autopilot import make_agent as make_reference_agent
from gp3_ros.core.errors import InputError

#: the learned agents: name -> which shipped model (models/policy/<name>.pt)
POLICY_AGENTS = ("gp3", "gp3-no-prediction", "gp3-cv", "imitation")
#: every agent `gp3 drive` / `gp3 evaluate` accept
AGENT_NAMES = ("autopilot", "follower", "random") + POLICY_AGENTS


def agent_driver(name: str) -> str:
    """``"sumo"`` when SUMO drives the ego (autopilot), else ``"policy"`` (our bicycle model)."""
    if name not in AGENT_NAMES:
        raise InputError(f"--agent {name!r} is not known (known: {', '.join(AGENT_NAMES)})")
    return "sumo" if name == "autopilot" else "policy"


def make_agent(name: str, seed: int = 0, world=None, checkpoint: str | Path | None = None):
    """An agent with ``reset(state)``, ``act(state, info) -> action (2,)``, ``ego_driver``, ``name``.

    ``world``: the DrivingWorld it drives in (the follower and the policies need it: route,
    town). ``checkpoint``: a policy checkpoint instead of the shipped model of ``name``.
    """
    agent_driver(name)
    if checkpoint is not None and name not in POLICY_AGENTS:
        raise InputError(f"--checkpoint is only for the learned agents ({', '.join(POLICY_AGENTS)}),"
                         f" not {name!r}")
    if name in POLICY_AGENTS:
        if world is None:
            raise InputError(f"the {name} agent needs the world it drives in")
        from gp3_ros.agents.policy_agent import PolicyAgent  # deferred: it imports torch

        return PolicyAgent.for_world(name, world, checkpoint=checkpoint)
    return make_reference_agent(name, seed, world)
