"""Driving with a learned model: the agent sees exactly the trainer's env observation."""

import numpy as np
import pytest
import torch

from gp3_ros.core.errors import InputError
from gp3_ros.observation.builder import load_observation_config
from gp3_ros.policy import PolicyConfig, load_policy, save_policy
from gp3_ros.policy.network import GP3NetPolicy


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    cfg = PolicyConfig(conv_channels=[4, 8], conv_kernels=[5, 3], conv_strides=[4, 4],
                       measurement_hidden=[16], state_hidden=32, state_dim=16, policy_hidden=16,
                       value_hidden=16)
    m = GP3NetPolicy(cfg, 21, 192, 192)
    with torch.no_grad():  # a bias towards throttle, so the drive goes somewhere
        m.alpha_head.bias[0] += 2.0
    p = tmp_path_factory.mktemp("pol") / "p.pt"
    save_policy(p, m, "cv", load_observation_config())
    return p


@pytest.mark.slow
def test_policy_agent_drives_as_the_env_policy_loop(checkpoint):
    from gp3_ros.agents import agent_driver, make_agent
    from gp3_ros.env.driving_env import DrivingEnv
    from gp3_ros.policy.observation import make_policy_builder
    from gp3_ros.world.world import DrivingWorld, load_world_config

    lp = load_policy(checkpoint)
    env = DrivingEnv(town="town02", density="regular", seed=0,
                     observation_builder=make_policy_builder("town02", lp.prediction,
                                                             lp.observation_config))
    env_actions, env_bev = [], []
    try:
        obs, _ = env.reset(seed=4)
        for _ in range(60):
            a = lp.act(obs["bev"], obs["measurements"])
            env_actions.append(a)
            env_bev.append(obs["bev"].copy())
            obs, r, term, trunc, _ = env.step(a)
            if term or trunc:
                break
    finally:
        env.close()
    assert agent_driver("gp3") == "policy"
    w = DrivingWorld(load_world_config(), "town02", "regular", 0)
    agent_actions = []
    try:
        state = w.reset(seed=4)
        agent = make_agent("gp3", 0, w, checkpoint=checkpoint)
        agent.reset(state)
        info: dict = {}
        for t in range(len(env_actions)):
            a = agent.act(state, info)
            assert np.array_equal(agent.last_observation.bev, env_bev[t])
            agent_actions.append(a)
            res = w.step(a)
            state, info = res.state, res.info
    finally:
        w.close()
    assert np.array_equal(np.array(env_actions), np.array(agent_actions))
    assert np.abs(np.array(agent_actions)).max() <= 1.0


def test_unknown_agent_and_bad_checkpoint(tmp_path):
    from gp3_ros.agents import make_agent

    with pytest.raises(InputError, match="not known"):
        make_agent("nope")
    with pytest.raises(InputError, match="only for the learned agents"):
        make_agent("autopilot", checkpoint=tmp_path / "x.pt")

    class _W:
        class town:
            net_path = "town02"

    with pytest.raises(InputError, match="does not exist"):
        make_agent("gp3", 0, _W(), checkpoint=tmp_path / "missing.pt")
