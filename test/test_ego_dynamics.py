"""The ego's kinematic bicycle: longitudinal limits, steering sign, turning radius, inversion."""

import math

import numpy as np
import pytest

from gp3_ros.core.config import from_dict
from gp3_ros.core.errors import ConfigError
from gp3_ros.world.ego_dynamics import BicycleModel, EgoConfig, split_action


def model(**kw) -> BicycleModel:
    m = BicycleModel(EgoConfig(**kw), dt=0.1)
    m.reset(0.0, 0.0, 0.0, 0.0)
    return m


def test_split_action_paper_convention():
    u = split_action([0.4, -0.2])
    assert (u.throttle, u.brake, u.steer) == (0.4, 0.0, -0.2)
    u = split_action([-0.7, 0.3])
    assert (u.throttle, u.brake, u.steer) == (0.0, 0.7, 0.3)
    u = split_action([5.0, -9.0])
    assert (u.throttle, u.brake, u.steer) == (1.0, 0.0, -1.0)
    with pytest.raises(ValueError):
        split_action([float("nan"), 0.0])
    with pytest.raises(ValueError):
        split_action([1.0])


def test_straight_line_acceleration_matches_limits():
    m = model(drag=0.0, rolling=0.0)
    m.step([1.0, 0.0])
    # From standstill: full throttle gives max_accel for one step.
    assert m.v == pytest.approx(0.1 * m.cfg.max_accel)
    for _ in range(99):
        m.step([1.0, 0.0])
    cx, cy = m.center
    assert cy == pytest.approx(0.0, abs=1e-9) and m.yaw == pytest.approx(0.0)
    assert cx > 50.0
    assert m.v < m.cfg.max_speed  # throttle fades towards the top speed, never beyond
    for _ in range(2000):
        m.step([1.0, 0.0])
    assert m.v <= m.cfg.max_speed + 1e-9


def test_braking_to_stop_and_no_reversing():
    m = model()
    m.reset(0.0, 0.0, 0.0, 20.0)
    m.step([-1.0, 0.0])
    decel = (20.0 - m.v) / 0.1
    assert decel == pytest.approx(m.cfg.max_decel + m.cfg.drag * 400 + m.cfg.rolling, rel=1e-6)
    steps = 0
    while m.v > 0 and steps < 100:
        m.step([-1.0, 0.0])
        steps += 1
    assert m.v == 0.0
    x_stop = m.center[0]
    for _ in range(50):
        m.step([-1.0, 0.0])
    assert m.v == 0.0 and m.center[0] == pytest.approx(x_stop)
    # Coasting decelerates (drag + rolling) but never goes below zero.
    m.reset(0.0, 0.0, 0.0, 1.0)
    for _ in range(200):
        m.step([0.0, 0.0])
    assert m.v == 0.0


def test_steer_right_turns_right():
    m = model()
    m.reset(0.0, 0.0, 0.0, 5.0)
    for _ in range(10):
        m.step([0.0, 1.0])
    assert m.yaw < 0.0  # right = negative yaw rate
    assert m.center[1] < 0.0
    m.reset(0.0, 0.0, 0.0, 5.0)
    for _ in range(10):
        m.step([0.0, -1.0])
    assert m.yaw > 0.0 and m.center[1] > 0.0


def test_turning_radius_is_wheelbase_over_tan_delta():
    m = model(drag=0.0, rolling=0.0)
    m.reset(m.cfg.rear_to_center, 0.0, 0.0, 4.0)  # rear axle at the origin
    steer = -0.5  # left
    delta = 0.5 * m.cfg.max_steer
    r_expected = m.cfg.wheelbase / math.tan(delta)
    pts = []
    for _ in range(300):
        m.step([0.0, steer])
        m.v = 4.0  # hold the speed: a pure circle
        pts.append((m.rx, m.ry))
    pts = np.array(pts)
    # The rear axle circles (0, R): a left turn from the origin heading +x.
    r = np.hypot(pts[:, 0], pts[:, 1] - r_expected)
    assert np.allclose(r, r_expected, rtol=1e-6)
    assert m.yaw_rate == pytest.approx(4.0 / r_expected, rel=1e-6)


def test_front_bumper_and_centre_geometry():
    m = model()
    m.reset(10.0, 5.0, math.pi / 2, 0.0)
    assert m.center == pytest.approx((10.0, 5.0))
    fx, fy = m.front_bumper
    assert fx == pytest.approx(10.0) and fy == pytest.approx(5.0 + m.cfg.length / 2)


def test_invert_recovers_the_action():
    m = model()
    rng = np.random.default_rng(0)
    for _ in range(200):
        v0 = float(rng.uniform(1.0, 20.0))
        a = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1)])
        m.reset(0.0, 0.0, 0.0, v0)
        m.step(a)
        rec = m.invert(v0, m.v, m.yaw)
        if m.v > 0:  # a brake that stops the car inside the step is not identifiable
            assert rec == pytest.approx(a, abs=1e-6)


def test_config_bounds_are_enforced():
    with pytest.raises(ConfigError, match="wheelbase"):
        from_dict(EgoConfig, {"wheelbase": -1.0}, "ego")
    with pytest.raises(ConfigError, match="unknown_key|not a known"):
        from_dict(EgoConfig, {"unknown_key": 1}, "ego")
