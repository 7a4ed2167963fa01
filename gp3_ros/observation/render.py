"""Pictures of one observation: every channel as a labelled tile plus a colour composite.

The composite follows the paper's / Roach's BEV figures: road grey, lane boundaries light grey,
route blue, future Gaussians as a heat overlay, past vehicles fading blue with the current frame
brightest, pedestrians magenta, light stop lines in their colours (stop signs white) and the ego box
(not a channel: drawn from the crop geometry) green. Matplotlib with the Agg backend (no screen);
the PNG is written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gp3_ros.core.files import write_atomic
from gp3_ros.observation.bev import BevGeometry


def _group(channels: list[str], prefix: str) -> list[int]:
    return [i for i, n in enumerate(channels) if n.startswith(prefix)]


def composite(bev: np.ndarray, channels: list[str], geom: BevGeometry, light_values: dict[str, int],
              ego_size: tuple[float, float] = (4.5, 1.9)) -> np.ndarray:
    """(H, W, 3) float RGB in [0, 1] of an observation.

    Each layer is blended only where it is non-zero (elsewhere its blend weight is 0 and the
    pixel stays as it is, bit for bit), so the cost follows the drawn pixels, not the crop: the
    planner draws it for ``/gp3/viz/bev`` on its one thread (about 50 ms drawing every pixel of
    every layer in float64, which delayed the next step's command, docs/ros.md)."""
    h, w = bev.shape[1:]
    img = np.zeros((h, w, 3))
    flat = img.reshape(-1, 3)  # a view: pixels as rows

    def paint(mask: np.ndarray, rgb, alpha=1.0) -> None:
        at = np.flatnonzero(mask)
        if at.size:
            flat[at] = flat[at] * (1 - alpha) + np.asarray(rgb, float) * alpha

    idx = {n: i for i, n in enumerate(channels)}
    if "road" in idx:
        paint(bev[idx["road"]] > 0, (0.33, 0.33, 0.33))
    if "sidewalks" in idx:
        paint(bev[idx["sidewalks"]] > 0, (0.18, 0.2, 0.24))
    if "route" in idx:
        paint(bev[idx["route"]] > 0, (0.25, 0.42, 0.75), 0.55)
    if "lane_boundaries" in idx:
        paint(bev[idx["lane_boundaries"]] > 0, (0.85, 0.85, 0.85), 0.9)
    fut = _group(channels, "future")
    if fut:
        peak = bev[fut].max(axis=0)
        on = np.flatnonzero(peak)
        if on.size:
            heat = peak.reshape(-1)[on] / 255.0
            # cv2, matplotlib: loaded on first use, not when this module is imported
            from matplotlib import colormaps

            rgb = colormaps["inferno"](0.35 + 0.65 * heat)[..., :3]
            a = (heat * 0.85)[..., None]
            flat[on] = flat[on] * (1 - a) + rgb * a
    veh = _group(channels, "vehicles_")
    for j, i in enumerate(veh):  # oldest first, the current frame last and brightest
        f = (j + 1) / len(veh)
        paint(bev[i] > 0, (0.15 + 0.05 * f, 0.35 + 0.4 * f, 0.55 + 0.45 * f), 0.35 + 0.65 * f)
    ped = _group(channels, "pedestrians_")
    for j, i in enumerate(ped):
        f = (j + 1) / len(ped)
        paint(bev[i] > 0, (0.95, 0.3, 0.95), 0.3 + 0.7 * f)
    lights = _group(channels, "lights_")
    if lights:
        v = bev[lights[-1]]
        for key, rgb in (("green", (0.1, 0.9, 0.2)), ("yellow", (1.0, 0.85, 0.1)),
                         ("red", (1.0, 0.1, 0.1)), ("stop_sign", (1.0, 1.0, 1.0))):
            if key in light_values:
                paint(v == light_values[key], rgb)
    stops = _group(channels, "stop_signs_")
    if stops:
        paint(bev[stops[-1]] > 0, (1.0, 1.0, 1.0))
    # The ego (no channel): a box at the ego pixel, heading up.
    import cv2

    col, row = geom.ego_pixel
    hl, hw = ego_size[0] * geom.ppm / 2, ego_size[1] * geom.ppm / 2
    box = np.array([[col - hw, row - hl], [col + hw, row - hl], [col + hw, row + hl],
                    [col - hw, row + hl]])
    ego_mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(ego_mask, [np.rint(box * 8).astype(np.int32)], 1, cv2.LINE_8, 3)
    paint(ego_mask > 0, (0.2, 1.0, 0.3))
    return img


def save_figure(bev: np.ndarray, channels: list[str], groups: list[str], geom: BevGeometry,
                light_values: dict[str, int], path: str | Path, title: str = "",
                measurements: np.ndarray | None = None) -> Path:
    """Write the tiles + composite PNG to ``path`` (atomically)."""
    # matplotlib: loaded on first use, not when this module is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    n = bev.shape[0]
    cols = 7
    rows = int(np.ceil(n / cols))
    fig = plt.figure(figsize=(4.2 + 2.0 * cols, max(4.6, 2.15 * rows + 0.6)), dpi=110)
    gs = fig.add_gridspec(rows, cols + 2, width_ratios=[1.05, 1.05] + [1] * cols,
                          wspace=0.08, hspace=0.28)
    ax = fig.add_subplot(gs[:, :2])
    ax.imshow(composite(bev, channels, geom, light_values), interpolation="nearest")
    ax.set_title("composite" + (f"\n{title}" if title else ""), fontsize=9)
    if measurements is not None:
        names = ["throttle", "brake", "steer", "vx", "vy"]
        txt = "  ".join(f"{k}={float(v) + 0.0:.2f}" for k, v in zip(names, measurements))
        ax.set_xlabel("O_m: " + txt, fontsize=7)
    ax.set_xticks([])
    ax.set_yticks([])
    for i in range(n):
        a = fig.add_subplot(gs[i // cols, 2 + i % cols])
        a.imshow(bev[i], cmap="gray", vmin=0, vmax=255, interpolation="nearest")
        a.set_title(f"{i}: {channels[i]}\n[{groups[i]}] max {int(bev[i].max())}", fontsize=6.5)
        a.set_xticks([])
        a.set_yticks([])
    try:
        write_atomic(path, lambda f: fig.savefig(f, format="png", bbox_inches="tight"))
    finally:
        plt.close(fig)
    return path


def save_observation(builder, obs, path: str | Path, title: str = "") -> Path:
    """Convenience: the figure of ``obs`` made by ``builder`` (for its table and geometry)."""
    p = builder.config.past
    light_values = {"green": p.green_value, "yellow": p.yellow_value, "red": p.red_value}
    if not p.stop_signs_channel:
        light_values["stop_sign"] = p.stop_sign_value
    groups = [row[1] for row in builder.channel_table()]
    return save_figure(obs.bev, obs.channels, groups, builder.geom, light_values, path, title,
                       obs.measurements)
