"""Future occupancy masks: Gaussian patches at predicted pixels, sigma mapping, edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from gp3_ros.core.config import from_dict
from gp3_ros.core.errors import ConfigError
from gp3_ros.core.state import PEDESTRIAN, VEHICLE
from gp3_ros.observation.bev import BevConfig, BevGeometry
from gp3_ros.observation.future_masks import FutureConfig, FutureMaskGenerator
from gp3_ros.prediction.interface import PredictedTrajectories

EGO = (100.0, 50.0, 0.0)  # heading east: +x is up in the crop, +y is left


def pred(xy, sigma, cls=VEHICLE, **kw) -> PredictedTrajectories:
    xy = np.asarray(xy, float)
    if xy.ndim == 2:
        xy = xy[None]
    n, t = xy.shape[:2]
    sigma = np.broadcast_to(np.asarray(sigma, float), (n, t)).copy()
    cls = np.broadcast_to(np.asarray(cls, np.uint8), (n,)).copy()
    return PredictedTrajectories(np.arange(n, dtype=np.int64), cls, xy, sigma, 0.4, **kw)


def gen(**cfg) -> FutureMaskGenerator:
    return FutureMaskGenerator(from_dict(FutureConfig, cfg), BevConfig())


def pixel_of(xy) -> tuple[float, float]:
    g = BevGeometry(BevConfig())
    col, row = g.apply(g.world_to_crop(*EGO), np.asarray(xy, float))
    return float(col), float(row)


def straight(n_steps=7, start=(110.0, 50.0), step=(2.0, 0.0)) -> np.ndarray:
    return np.asarray(start) + np.arange(1, n_steps + 1)[:, None] * np.asarray(step)


def reference(g: FutureMaskGenerator, p: PredictedTrajectories) -> np.ndarray:
    """Per-pixel brute force of the documented formula (max over agents, 3-sigma square)."""
    c = g.config
    h, w = g.geom.height, g.geom.width
    m = g.geom.world_to_crop(*EGO)
    rows, cols = np.mgrid[0:h, 0:w].astype(float)
    out = np.zeros((c.steps, h, w))
    for i in range(len(p)):
        for k in range(c.steps):
            col, row = g.geom.apply(m, p.xy[i, k])
            s = g.sigma_px(p.sigma[i, k])
            ic, ir = np.rint(col), np.rint(row)
            r = np.ceil(c.truncate_sigmas * s)
            inside = (np.abs(cols - ic) <= r) & (np.abs(rows - ir) <= r)
            inside &= (np.abs(cols - col) <= c.truncate_sigmas * s)
            inside &= (np.abs(rows - row) <= c.truncate_sigmas * s)
            val = np.exp(-((cols - col) ** 2 + (rows - row) ** 2) / (2 * s * s)) * inside
            out[k] = np.maximum(out[k], val)
    return out * 255.0


def test_peak_at_the_predicted_pixel():
    g = gen()
    traj = straight()
    masks = g.render(pred(traj, 0.5), EGO)
    assert masks.shape == (6, 192, 192) and masks.dtype == np.uint8
    for k in range(6):
        col, row = pixel_of(traj[k])
        r, c = np.unravel_index(np.argmax(masks[k]), masks[k].shape)
        assert (c, r) == (round(col), round(row))
        assert masks[k].max() == 255
    # 12 m ahead at step 1: 60 px above the ego pixel
    assert pixel_of(traj[0]) == pytest.approx((96.0, 152.0 - 60.0))


def test_matches_the_brute_force_formula():
    g = gen()
    rng = np.random.default_rng(3)
    xy = np.array([100.0, 50.0]) + rng.uniform(-25, 25, (5, 7, 2))
    sigma = rng.uniform(0.0, 2.5, (5, 7))
    p = pred(xy, sigma)
    got = g.render(p, EGO).astype(float)
    ref = reference(g, p)
    assert np.abs(got - ref).max() <= 1.0  # floor quantisation only
    assert got.max() > 200


def test_width_grows_with_sigma():
    g = gen()
    traj = straight()
    widths = []
    for s in (0.5, 1.0, 2.0):
        m = g.render(pred(traj, s), EGO)[0]
        widths.append(np.count_nonzero(m[int(round(pixel_of(traj[0])[1]))] >= 128))
    assert widths[0] < widths[1] < widths[2]
    # full width at half maximum = 2 sqrt(2 ln 2) sigma_px, sigma_px = sigma_m * 5 px/m
    assert widths[2] == pytest.approx(2 * np.sqrt(2 * np.log(2)) * 10.0, abs=1.5)


def test_sigma_mapping_and_floor():
    g = gen(sigma_floor_px=4.0, sigma_scale=1.5)
    np.testing.assert_allclose(g.sigma_px([0.0, 0.2, 1.0]), [4.0, 4.0, 7.5])
    m0 = g.render(pred(straight(), 0.0), EGO)[0]
    m1 = gen(sigma_floor_px=4.0).render(pred(straight(), 0.8), EGO)[0]  # 0.8 m * 5 = 4 px
    np.testing.assert_array_equal(m0, m1)


def test_zero_agents_give_all_zero_masks():
    g = gen()
    masks = g.render(PredictedTrajectories.empty(), EGO)
    assert masks.shape == (6, 192, 192) and not masks.any()
    vehicles_only = gen(classes=["vehicle"])
    assert not vehicles_only.render(pred(straight(), 0.5, PEDESTRIAN), EGO).any()


def test_agents_outside_the_crop_do_not_crash():
    g = gen()
    far = np.array([1e6, -1e6]) + np.zeros((7, 2))
    edge = straight(start=(100.0, 50.0 + 19.4), step=(0.5, 0.0))  # at the left border
    nan = np.full((7, 2), np.nan)
    p = pred(np.stack([far, edge, nan]), np.array([[0.5], [1.0], [0.5]]))
    masks = g.render(p, EGO)
    assert masks[:, :, :3].max() > 0  # the half patch on the left edge is there
    assert masks[:, :, 20:].max() == 0
    behind = pred(straight(start=(60.0, 50.0), step=(-3.0, 0.0)), 0.5)
    assert not g.render(behind, EGO).any()


def test_overlapping_patches_combine_by_max():
    g = gen()
    a = straight(start=(110.0, 50.0))
    b = straight(start=(110.0, 51.0))  # 1 m = 5 px to the left
    both = g.render(pred(np.stack([a, b]), 0.8), EGO)
    one = g.render(pred(a, 0.8), EGO)
    two = g.render(pred(b, 0.8), EGO)
    np.testing.assert_array_equal(both, np.maximum(one, two))


def test_weighted_modes_and_separate_classes():
    xy = straight()
    modes = np.stack([xy, xy + np.array([0.0, 5.0])])[None]  # (1, 2, 7, 2)
    p = pred(xy, 0.5, mode_xy=modes, mode_sigma=np.full((1, 2, 7), 0.5),
             mode_prob=np.array([[0.75, 0.25]]))
    w = gen(modes="weighted").render(p, EGO)[0]
    c2, r2 = pixel_of(modes[0, 1, 0])
    assert w.max() == 255 and w[round(r2), round(c2)] == int(255.999 / 3)  # 0.25 / 0.75
    assert gen().render(p, EGO)[0][round(r2), round(c2)] == 0  # most likely mode only
    sep = gen(separate_classes=True)
    assert sep.n_channels == 12 and sep.channel_names()[6] == "future_pedestrians_t+0.4s"
    masks = sep.render(pred(np.stack([xy, xy]), 0.5, np.array([VEHICLE, PEDESTRIAN])), EGO)
    assert masks[0].max() == 255 and masks[6].max() == 255
    ped_only = sep.render(pred(xy, 0.5, PEDESTRIAN), EGO)
    assert not ped_only[:6].any() and ped_only[6:].max() == 255


def test_steps_beyond_the_horizon_are_an_error():
    g = gen(steps=6)
    with pytest.raises(ConfigError, match="horizon"):
        g.render(pred(straight(n_steps=3), 0.5), EGO)
    with pytest.raises(ConfigError, match="future.classes"):
        from_dict(FutureConfig, {"classes": []})
