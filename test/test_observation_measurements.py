"""O_m has one definition: the env, the builder, the policy agent and the planner node's
conversions all give the env's clipped vector (what PPO and DAgger trained on)."""

from __future__ import annotations

import dataclasses

import numpy as np

from gp3_ros.core.state import EgoState
from gp3_ros.observation.measurements import MEASUREMENTS_SPACE, measurements

EGO = EgoState(x=1.0, y=2.0, yaw=0.3, speed=8.0, vx=8.0, vy=0.1, steer=-0.05, throttle=0.4,
               brake=0.0, length=4.4, width=1.8)


def test_in_range_is_the_raw_vector_and_out_of_range_is_clipped():
    m = measurements(EGO)
    assert m.dtype == np.float32 and m.shape == (5,)
    assert m.tobytes() == np.array([0.4, 0.0, -0.05, 8.0, 0.1], np.float32).tobytes()
    wild = dataclasses.replace(EGO, throttle=1.7, brake=-0.2, steer=-3.0, vx=250.0, vy=-101.0)
    assert measurements(wild).tolist() == [1.0, 0.0, -1.0, 100.0, -100.0]
    assert MEASUREMENTS_SPACE.contains(measurements(wild))


def test_every_caller_uses_the_one_definition():
    from gp3_ros.agents import policy_agent
    from gp3_ros.env import driving_env
    from gp3_ros.nodes import messages
    from gp3_ros.observation import builder

    assert driving_env.measurements is measurements
    assert driving_env.MEASUREMENTS_SPACE is MEASUREMENTS_SPACE
    assert messages.measurements is measurements
    assert policy_agent.measurements is measurements
    assert builder.measurements is measurements
