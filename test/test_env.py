"""Gymnasium API of DrivingEnv and the multi-process vector env."""

import gymnasium as gym
import numpy as np
import pytest

from gp3_ros.core.state import WorldState
from gp3_ros.env import DrivingEnv, make_vector_env


@pytest.fixture(scope="module")
def env():
    e = DrivingEnv(town="town01", density="regular", seed=0, state_in_info=True)
    yield e
    e.close()


def test_spaces(env):
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert isinstance(env.observation_space, gym.spaces.Dict)
    obs, info = env.reset(seed=4)
    assert env.observation_space.contains(obs)
    assert isinstance(info["state"], WorldState)
    obs, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
    assert env.observation_space.contains(obs)
    m = obs["measurements"]
    assert m[0] == 1.0 and m[1] == 0.0 and m[3] > 0.0  # throttle, no brake, moving forward
    assert isinstance(reward, float) and set(info["terms"]) >= {"r_route", "r_halt", "r_vel",
                                                                 "r_pos", "r_hd", "r_act"}
    assert reward == pytest.approx(sum(info["terms"].values()))
    obs, *_ = env.step(np.array([-0.5, 0.2], np.float32))
    assert obs["measurements"][:3].tolist() == pytest.approx([0.0, 0.5, 0.2])


@pytest.mark.slow
def test_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    # The checker compares infos of two seeded runs with ==: leave the WorldState out.
    e = DrivingEnv(town="town01", density="regular", seed=0, state_in_info=False)
    check_env(e, skip_render_check=True)
    e.close()


def test_reset_seed_determinism(env):
    def roll(seed):
        obs, info = env.reset(seed=seed)
        out = [info["state"].ego.xy.copy()]
        rng = np.random.default_rng(0)
        for _ in range(60):
            obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            out.append(np.r_[info["state"].ego.xy, r])
            if term or trunc:
                break
        return out

    a, b = roll(9), roll(9)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def test_termination_on_infraction(env):
    env.reset(seed=2)
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.array([1.0, 1.0], np.float32))  # circle right
        if term:
            break
    assert term and info["infractions"]


@pytest.mark.slow
def test_vector_env_two_workers_two_towns():
    venv = make_vector_env(["town01", "town02"], n_envs=2, density="empty", seed=0)
    try:
        obs, info = venv.reset(seed=3)
        assert obs["measurements"].shape == (2, 5)
        assert list(info["town"]) == ["town01", "town02"]
        done_any = False
        for k in range(200):
            a = np.array([[1.0, 1.0], [0.5, 0.0]], np.float32)  # worker 0 crashes, 1 drives on
            obs, rew, term, trunc, info = venv.step(a)
            assert obs["measurements"].shape == (2, 5) and rew.shape == (2,)
            done_any |= bool(term[0])
            if done_any and k > 5:
                break
        assert done_any
        # Autoreset (next-step mode): the step after a termination restarts that worker.
        obs, rew, term, trunc, info = venv.step(np.zeros((2, 2), np.float32))
        assert not term[0]
    finally:
        venv.close()
    assert venv.closed


_ORPHAN_SCRIPT = """
import os, sys
from gp3_ros.env import make_vector_env
if __name__ == "__main__":
    venv = make_vector_env(["town01"], n_envs=1, density="empty", seed=0)
    venv.reset(seed=0)
    print(" ".join(str(p.pid) for p in venv.processes), flush=True)
    os._exit(0)  # die without closing: the worker must notice and go
"""


@pytest.mark.slow
def test_vector_env_workers_exit_when_the_parent_dies(tmp_path):
    import os
    import subprocess
    import sys
    import time

    script = tmp_path / "orphan.py"
    script.write_text(_ORPHAN_SCRIPT)
    p = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120)
    pids = [int(x) for x in p.stdout.split()]
    assert pids, p.stderr

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        try:  # a zombie (exited, not yet reaped by init) counts as gone
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split(")")[-1].split()[0] != "Z"
        except OSError:
            return False

    deadline = time.time() + 15
    while time.time() < deadline and any(alive(q) for q in pids):
        time.sleep(0.2)
    assert not any(alive(q) for q in pids)


def test_observation_builder_plugs_in():
    """With the GP3Net observation builder the observation is {"bev", "measurements"}."""
    e = DrivingEnv(town="town01", density="empty", seed=0, observation_builder="default")
    try:
        obs, info = e.reset(seed=1)
        assert set(obs) == {"bev", "measurements"}
        assert obs["bev"].dtype == np.uint8 and obs["bev"].ndim == 3
        assert e.observation_space.contains(obs)
        for _ in range(5):
            obs, *_ = e.step(np.array([0.5, 0.0], np.float32))
        assert e.observation_space.contains(obs)
        assert obs["measurements"][0] == pytest.approx(0.5)
    finally:
        e.close()
