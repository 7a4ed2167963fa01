"""The GP3Net driving policy: network (:mod:`.network`), Beta action head (:mod:`.distribution`),
sizes (:mod:`.config`, ``config/policy.yaml``) and safe checkpoints (:mod:`.checkpoint`).

:func:`load_policy` is the one way every user (``gp3 drive``, the evaluation suites, the planner
node) gets a ready-to-drive model::

    lp = load_policy("gp3")                  # shipped: models/policy/gp3.pt
    lp.prediction                            # "graph" | "cv" | "none": the O_f it was trained with
    lp.observation_config                    # the ObservationConfig it was trained with
    action = lp.act(bev, measurements)       # deterministic [acc, steer], float64 (2,)
"""

from __future__ import annotations

from gp3_ros.policy.checkpoint import (PREDICTION_MODES, SHIPPED_POLICIES, LoadedPolicy,
                                       load_policy, policy_path, save_policy)
from gp3_ros.policy.config import PolicyConfig, load_policy_config

__all__ = ["PREDICTION_MODES", "SHIPPED_POLICIES", "LoadedPolicy", "PolicyConfig", "load_policy",
           "load_policy_config", "policy_path", "save_policy"]
