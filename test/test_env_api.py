"""The environment as trainers outside the project see it, and the expert labels DAgger uses."""

import numpy as np
import pytest

from gp3_ros.env import ENV_ID, MEASUREMENTS_SPACE, DrivingEnv


@pytest.mark.slow
def test_check_env_default_arguments_measurements_mode():
    from gymnasium.utils.env_checker import check_env

    e = DrivingEnv()
    try:
        check_env(e, skip_render_check=True)
        assert e.observation_space["measurements"] == MEASUREMENTS_SPACE
    finally:
        e.close()


@pytest.mark.slow
def test_check_env_observation_mode_and_render():
    from gymnasium.utils.env_checker import check_env

    e = DrivingEnv(observation_builder="default", prediction="cv", render_mode="rgb_array")
    try:
        check_env(e)
        assert e.observation_space["measurements"] == MEASUREMENTS_SPACE
        obs, _ = e.reset(seed=3)
        img = e.render()
        assert img.dtype == np.uint8 and img.shape == obs["bev"].shape[1:] + (3,)
        assert img.max() > 0
    finally:
        e.close()


def test_gymnasium_make_with_the_world_episode_limit():
    import gymnasium

    from gp3_ros.world.world import load_world_config

    spec = gymnasium.spec(ENV_ID)
    assert spec.max_episode_steps == load_world_config().max_episode_steps
    e = gymnasium.make(ENV_ID, town="town02", density="empty")
    try:
        obs, info = e.reset(seed=1)
        assert e.observation_space.contains(obs) and info["town"] == "town02"
    finally:
        e.close()


@pytest.mark.slow
def test_prediction_modes_change_only_future_channels():
    """none -> O_f all zero; cv and graph -> O_f drawn; O_c / O_p identical for one state."""
    outs = {}
    for pred in ("none", "cv", "graph"):
        e = DrivingEnv(town="town01", density="dense", seed=0, observation_builder="default",
                       prediction=pred)
        try:
            obs, _ = e.reset(seed=5)
            for _ in range(30):
                obs, *_ = e.step(np.array([0.0, 0.0], np.float32))
            outs[pred] = obs["bev"]
        finally:
            e.close()
    nf = 6
    assert not outs["none"][-nf:].any()
    assert outs["cv"][-nf:].any() and outs["graph"][-nf:].any()
    assert np.array_equal(outs["none"][:-nf], outs["cv"][:-nf])
    assert np.array_equal(outs["cv"][:-nf], outs["graph"][:-nf])
    assert not np.array_equal(outs["cv"][-nf:], outs["graph"][-nf:])


def test_expert_labels_are_the_follower_actions_at_those_states():
    """Driving the env by its own expert labels reproduces the follower agent's drive through
    the world step for step: each label is the follower's action for the state it came with.
    (One SUMO per process: the two drives run one after the other.)"""
    from gp3_ros.agents.autopilot import RouteFollowerAgent
    from gp3_ros.world.world import DrivingWorld, load_world_config

    e = DrivingEnv(town="town01", density="regular", seed=0, expert="follower")
    env_xy, env_labels = [], []
    try:
        obs, info = e.reset(seed=11)
        assert "expert_action" not in info  # no label before the world has a v_assigned
        a = np.zeros(2)
        for t in range(150):
            obs, r, term, trunc, info = e.step(a)
            env_xy.append(e.world.state.ego.xy)
            a = info["expert_action"]
            env_labels.append(a)
            if term or trunc:
                break
    finally:
        e.close()
    w = DrivingWorld(load_world_config(), "town01", "regular", 0)
    w_xy, w_actions = [], []
    try:
        state = w.reset(seed=11)
        follower = RouteFollowerAgent(w)
        follower.reset(state)
        a = np.zeros(2)
        for t in range(len(env_xy)):
            res = w.step(a)
            w_xy.append(res.state.ego.xy)
            a = follower.act(res.state, res.info)
            w_actions.append(a)
    finally:
        w.close()
    assert np.allclose(np.array(env_xy), np.array(w_xy))
    assert np.allclose(np.array(env_labels), np.array(w_actions), atol=1e-6)
    assert np.linalg.norm(env_xy[-1] - env_xy[0]) > 10.0  # it really drove
