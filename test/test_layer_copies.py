"""The faster paths of the layer images (issue 21, docs/ros.md "Speed") give what the plain ones
gave, bit for bit: the BEV composite blending only drawn pixels, the cv2 channel interleaving of
the layer messages, and the planner's channels-last stacking the policy takes as it is."""

from __future__ import annotations

import numpy as np

from gp3_ros.nodes import messages as M
from gp3_ros.nodes.planner_core import stack_layers
from gp3_ros.observation.bev import BevConfig, BevGeometry
from gp3_ros.observation.builder import channel_table_of, load_observation_config
from gp3_ros.observation.render import composite
from gp3_ros.policy.layout import network_layout


def _dense_composite(bev, channels, geom, light_values, ego_size=(4.5, 1.9)):
    """The composite as it was: every layer blended over every pixel (weight 0 off the layer)."""
    import cv2
    from matplotlib import colormaps

    h, w = bev.shape[1:]
    img = np.zeros((h, w, 3))
    m = bev.astype(float) / 255.0

    def paint(mask, rgb, alpha=1.0):
        a = np.clip(mask, 0, 1)[..., None] * alpha
        img[:] = img * (1 - a) + np.asarray(rgb, float) * a

    idx = {n: i for i, n in enumerate(channels)}
    group = lambda prefix: [i for i, n in enumerate(channels) if n.startswith(prefix)]  # noqa
    paint(m[idx["road"]] > 0, (0.33, 0.33, 0.33))
    paint(m[idx["route"]] > 0, (0.25, 0.42, 0.75), 0.55)
    paint(m[idx["lane_boundaries"]] > 0, (0.85, 0.85, 0.85), 0.9)
    heat = m[group("future")].max(axis=0)
    rgb = colormaps["inferno"](0.35 + 0.65 * heat)[..., :3]
    a = (heat * 0.85)[..., None]
    img[:] = img * (1 - a) + rgb * a
    veh = group("vehicles_")
    for j, i in enumerate(veh):
        f = (j + 1) / len(veh)
        paint(m[i] > 0, (0.15 + 0.05 * f, 0.35 + 0.4 * f, 0.55 + 0.45 * f), 0.35 + 0.65 * f)
    ped = group("pedestrians_")
    for j, i in enumerate(ped):
        f = (j + 1) / len(ped)
        paint(m[i] > 0, (0.95, 0.3, 0.95), 0.3 + 0.7 * f)
    v = bev[group("lights_")[-1]]
    for key, c in (("green", (0.1, 0.9, 0.2)), ("yellow", (1.0, 0.85, 0.1)),
                   ("red", (1.0, 0.1, 0.1)), ("stop_sign", (1.0, 1.0, 1.0))):
        paint(v == light_values[key], c)
    col, row = geom.ego_pixel
    hl, hw = ego_size[0] * geom.ppm / 2, ego_size[1] * geom.ppm / 2
    box = np.array([[col - hw, row - hl], [col + hw, row - hl], [col + hw, row + hl],
                    [col - hw, row + hl]])
    ego = np.zeros((h, w), np.uint8)
    cv2.fillPoly(ego, [np.rint(box * 8).astype(np.int32)], 1, cv2.LINE_8, 3)
    paint(ego > 0, (0.2, 1.0, 0.3))
    return img


def test_composite_equals_the_dense_blend_bit_for_bit():
    c = load_observation_config(None)
    geom = BevGeometry(c.bev)
    names = [r[0] for r in channel_table_of(c)]
    p = c.past
    values = {"green": p.green_value, "yellow": p.yellow_value, "red": p.red_value,
              "stop_sign": p.stop_sign_value}
    rng = np.random.default_rng(5)
    for density in (0.0, 0.03, 0.4, 1.0):
        bev = ((rng.random((len(names), geom.height, geom.width)) < density)
               * rng.integers(1, 256, (len(names), geom.height, geom.width))).astype(np.uint8)
        lights = [i for i, n in enumerate(names) if n.startswith("lights_")]
        on = bev[lights] > 0
        bev[lights] = np.where(on, rng.choice([80, 170, 255, 210], size=on.shape), 0)
        got, want = composite(bev, names, geom, values), _dense_composite(bev, names, geom,
                                                                           values)
        assert got.dtype == want.dtype and np.array_equal(got.view(np.uint64),
                                                          want.view(np.uint64)), density


def test_layer_messages_carry_the_channels_last_bytes():
    rng = np.random.default_rng(6)
    for c in (1, 6, 15):
        layers = rng.integers(0, 256, (c, 24, 32), dtype=np.uint8)
        msg = M.layers_to_image(layers, 7)
        assert bytes(msg.data) == np.ascontiguousarray(layers.transpose(1, 2, 0)).tobytes()
        back, ns = M.layers_from_image(msg, c, 24, 32, "layers")
        assert ns == 7 and np.array_equal(back, layers)


def test_stacked_layers_are_the_concatenation_stored_as_the_policy_takes_it():
    g = BevGeometry(BevConfig())
    rng = np.random.default_rng(7)
    parts = [M.layers_from_image(M.layers_to_image(
        rng.integers(0, 256, (n, g.height, g.width), dtype=np.uint8), 1), n, g.height, g.width,
        "x")[0] for n in (15, 6)]
    bev = stack_layers(parts)
    assert np.array_equal(bev, np.concatenate(parts))
    hwc = network_layout(bev)
    assert np.shares_memory(hwc, bev)  # no conversion left for the policy
    assert np.array_equal(hwc, np.ascontiguousarray(np.concatenate(parts).transpose(1, 2, 0)))
    plain = [np.ascontiguousarray(x) for x in parts]  # channels-first input stacks too
    assert np.array_equal(stack_layers(plain), np.concatenate(plain))
