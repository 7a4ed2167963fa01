"""The trainer's observation path: workers render, convert to the network layout once, and the
batch crosses the process boundary through shared memory, pixel for pixel the single env's."""

import numpy as np
import pytest

from gp3_ros.env.driving_env import DrivingEnv
from gp3_ros.env.vector_env import make_vector_env
from gp3_ros.policy.layout import network_layout


@pytest.mark.slow
def test_vector_env_in_the_network_layout_equals_the_single_env_converted_once():
    single = DrivingEnv(town="town02", density="empty", seed=5, observation_builder="default",
                        prediction="cv")
    venv = make_vector_env(["town02"], n_envs=1, density="empty", seed=5,
                           observation_builder="default", prediction="cv",
                           autoreset_mode="SameStep", bev_layout="hwc")
    try:
        assert venv.single_observation_space["bev"].shape == (192, 192, 21)
        o1, _ = single.reset(seed=11)
        ov, _ = venv.reset(seed=[11])
        batches = []
        for t in range(6):
            assert ov["bev"].shape == (1, 192, 192, 21)
            assert np.array_equal(ov["bev"][0], network_layout(o1["bev"])), t
            assert np.array_equal(ov["measurements"][0], o1["measurements"])
            batches.append(ov["bev"])
            a = np.array([0.6, 0.0], np.float32)
            o1, *_ = single.step(a)
            ov, *_ = venv.step(a[None])
        # each returned batch is its own copy, not a view of the shared buffer the next step
        # overwrites
        assert not any(np.shares_memory(batches[0], b) for b in batches[1:])
        assert not np.array_equal(batches[0], batches[-1])  # the car moved: the BEV changed
    finally:
        venv.close()
        single.close()
