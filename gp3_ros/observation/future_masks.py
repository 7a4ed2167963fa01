"""Future occupancy masks O_f: one 2-D symmetric Gaussian patch per predicted agent position.

The paper's patch (section "Future Mask Generation") is printed as
``g = exp(((x - x0)^2 + (y - y0)^2) / (2 sigma^2))``: without the minus sign it would grow away
from the mean, so that is a typo; we use ``g = exp(-((x - x0)^2 + (y - y0)^2) / (2 sigma^2))``,
peak 1 at the predicted pixel, scaled to 0..255 and truncated at ``truncate_sigmas`` sigma.

Sigma in pixels from the predicted position std (metres):
``sigma_px = max(sigma_floor_px, sigma_m * px_per_m * sigma_scale)``. The floor keeps a near-certain
prediction visible as roughly a car-sized blob; ``sigma_scale`` trades calibration for sharpness.
Patches of all agents in one future step are combined by MAX (overlap never saturates or sums).

Vectorised: all visible (agent, step) points are evaluated at once as the outer product of two 1-D
Gaussians (stamp of each step's largest radius) and written with one ``np.maximum.at`` per future
step straight into the output (a Python loop over the T' steps, none over agents). Stamp pixels
outside the crop get weight 0 and a clamped index, so no padded canvas is needed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gp3_ros.core.config import param
from gp3_ros.core.errors import ConfigError
from gp3_ros.core.state import CLASS_NAMES
from gp3_ros.observation.bev import BevConfig, BevGeometry
from gp3_ros.prediction.interface import PredictedTrajectories


@dataclass
class FutureConfig:
    steps: int = param(6, "future masks rendered: predicted steps 1..steps (0.4 s apart)",
                       lo=0, hi=50)
    classes: list[str] = param(["vehicle", "pedestrian"], "agent classes drawn in O_f "
                               "(vehicle, pedestrian)")
    separate_classes: bool = param(False, "one mask per class and step instead of one per step")
    sigma_floor_px: float = param(4.0, "smallest Gaussian sigma (px); 4 px = 0.8 m at 5 px/m",
                                  lo=0.1, hi=100.0)
    sigma_scale: float = param(1.0, "sigma_px = max(floor, sigma_m * px_per_m * sigma_scale)",
                               lo=0.0, hi=100.0)
    truncate_sigmas: float = param(3.0, "patch radius in sigmas (zero beyond)", lo=0.5, hi=10.0)
    modes: str = param("most_likely", "most_likely: the paper's most probable trajectory; "
                       "weighted: every mode, peak scaled by prob / max prob",
                       choices=["most_likely", "weighted"])

    def validate(self) -> None:
        bad = [c for c in self.classes if c not in ("vehicle", "pedestrian")]
        if bad:
            raise ConfigError(f"future.classes = {bad[0]!r} must be 'vehicle' or 'pedestrian'")
        if not self.classes and self.steps > 0:
            raise ConfigError("future.classes = [] must name at least one class when steps > 0")
        if len(set(self.classes)) != len(self.classes):
            raise ConfigError(f"future.classes = {self.classes!r} has duplicates")

    @property
    def class_ids(self) -> list[int]:
        name_to_id = {v: k for k, v in CLASS_NAMES.items()}
        return [name_to_id[c] for c in self.classes]


@dataclass
class _Points:
    """Flat list of Gaussian centres in crop pixels."""

    col: np.ndarray
    row: np.ndarray
    sigma: np.ndarray  # px
    amp: np.ndarray  # peak in (0, 1]
    channel: np.ndarray  # output channel index


class FutureMaskGenerator:
    """Predicted trajectories -> (T', H, W) uint8 masks in the ego crop frame."""

    def __init__(self, config: FutureConfig | None = None, bev: BevConfig | None = None,
                 dt: float = 0.4):
        self.config = config or FutureConfig()
        self.dt = float(dt)  # seconds between predicted steps (channel labels only)
        self.bev = bev or BevConfig()
        self.geom = BevGeometry(self.bev)
        self._class_ids = self.config.class_ids

    @property
    def n_channels(self) -> int:
        c = self.config
        return c.steps * (len(c.classes) if c.separate_classes else 1)

    def channel_names(self) -> list[str]:
        c = self.config
        names = []
        if c.separate_classes:
            for cls in c.classes:
                names += [f"future_{cls}s_t+{self.dt * k:.1f}s" for k in range(1, c.steps + 1)]
        else:
            names = [f"future_t+{self.dt * k:.1f}s" for k in range(1, c.steps + 1)]
        return names

    def sigma_px(self, sigma_m: np.ndarray) -> np.ndarray:
        """The documented sigma mapping metres -> pixels (with the configured floor)."""
        c = self.config
        return np.maximum(c.sigma_floor_px, np.asarray(sigma_m, float) * self.bev.px_per_m
                          * c.sigma_scale)

    def points(self, pred: PredictedTrajectories, m: np.ndarray) -> _Points:
        """The Gaussian centres (crop px), sigmas (px), peaks and channels of ``pred``."""
        c = self.config
        steps = c.steps
        if pred.horizon < steps:
            raise ConfigError(f"future.steps = {steps} exceeds the predictor horizon "
                              f"{pred.horizon}")
        cls_ids = self._class_ids
        keep = pred.agent_class == cls_ids[0]
        for k in cls_ids[1:]:
            keep |= pred.agent_class == k
        if keep.all():
            keep = slice(None)  # the usual case: no copy
        if c.modes == "weighted" and pred.mode_xy is not None and pred.mode_prob is not None:
            xy = pred.mode_xy[keep][:, :, :steps]  # (N, M, T, 2)
            sig = (pred.mode_sigma[keep][:, :, :steps] if pred.mode_sigma is not None
                   else np.broadcast_to(pred.sigma[keep][:, None, :steps], xy.shape[:3]))
            prob = pred.mode_prob[keep]
            amp = prob / np.maximum(prob.max(axis=1, keepdims=True), 1e-12)  # (N, M)
            n, nm = xy.shape[:2]
            amp = np.broadcast_to(amp[:, :, None], (n, nm, steps))
            agent_cls = np.broadcast_to(np.asarray(pred.agent_class[keep])[:, None, None],
                                        (n, nm, steps))
            step = np.broadcast_to(np.arange(steps)[None, None, :], (n, nm, steps))
        else:
            xy = pred.xy[keep, :steps]  # (N, T, 2)
            sig = pred.sigma[keep, :steps]
            n = xy.shape[0]
            amp = np.ones(n * steps)
            agent_cls = np.repeat(pred.agent_class[keep], steps)
            step = np.tile(np.arange(steps), n)
        px = xy.reshape(-1, 2) @ m[:, :2].T + m[:, 2]
        sigma = self.sigma_px(sig.reshape(-1))
        if c.separate_classes:
            lut = np.zeros(max(cls_ids) + 1, np.int64)
            lut[cls_ids] = np.arange(len(cls_ids))  # class id -> position in config.classes
            channel = lut[agent_cls.reshape(-1)] * steps + step.reshape(-1)
        else:
            channel = step.reshape(-1)
        return _Points(px[:, 0], px[:, 1], sigma, np.asarray(amp, float).reshape(-1), channel)

    def render(self, pred: PredictedTrajectories, ego_pose) -> np.ndarray:
        """(T', H, W) uint8 masks for an ego at ``ego_pose`` = (x, y, yaw) or an EgoState."""
        if hasattr(ego_pose, "yaw"):
            x, y, yaw = ego_pose.x, ego_pose.y, ego_pose.yaw
        else:
            x, y, yaw = ego_pose
        return self.render_with_matrix(pred, self.geom.world_to_crop(x, y, yaw))

    def render_with_matrix(self, pred: PredictedTrajectories, m: np.ndarray) -> np.ndarray:
        h, w = self.geom.height, self.geom.width
        out = np.zeros((self.n_channels, h, w), np.uint8)
        if self.n_channels == 0 or len(pred) == 0:
            return out
        p = self.points(pred, m)
        self.stamp(out, p)
        return out

    def stamp(self, out: np.ndarray, p: _Points) -> None:
        """Write the Gaussians of ``p`` into ``out`` (C, H, W), max-combined, 0..255."""
        c = self.config
        h, w = out.shape[1:]
        if p.col.shape[0] == 0:
            return
        radius = np.ceil(c.truncate_sigmas * p.sigma)
        ic = np.rint(p.col)  # stamp centre pixel (float; NaN/inf fail every test below)
        ir = np.rint(p.row)
        vis = ((ic >= -radius) & (ic <= w - 1 + radius) & (ir >= -radius) & (ir <= h - 1 + radius)
               & (p.amp > 0))
        if not vis.any():
            return
        # Visible points grouped by channel (stable sort: deterministic order).
        order = np.flatnonzero(vis)
        order = order[np.argsort(p.channel[order], kind="stable")]
        col, row, sig, amp, ch = (p.col[order], p.row[order], p.sigma[order], p.amp[order],
                                  p.channel[order])
        ic, ir, radius = ic[order], ir[order], radius[order].astype(np.int64)
        counts = np.bincount(ch, minlength=out.shape[0])
        starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        present = np.flatnonzero(counts)
        r_ch = np.maximum.reduceat(radius, starts[present])  # one stamp size per channel
        # 1-D Gaussians of every point on the largest stamp, in one expression. Truncation at
        # truncate_sigmas per axis (support: the 3-sigma square; outside the 3-sigma circle the
        # values are < exp(-4.5) = 1.1 % of the peak).
        rm = int(r_ch.max())
        off = np.arange(-rm, rm + 1, dtype=np.float32)
        inv = (-0.5 / (sig * sig)).astype(np.float32)[:, None]
        lim = (c.truncate_sigmas * sig).astype(np.float32)[:, None]
        dx = (ic - col).astype(np.float32)[:, None] + off
        dy = (ir - row).astype(np.float32)[:, None] + off
        gx = np.where(np.abs(dx) <= lim, np.exp(dx * dx * inv), np.float32(0.0))
        gy = np.where(np.abs(dy) <= lim, np.exp(dy * dy * inv), np.float32(0.0))
        gy *= (255.999 * amp).astype(np.float32)[:, None]  # floor -> 255 exactly at the peak
        # Rows / columns of every stamp; those outside the crop get a zero weight and are clamped
        # to the border, where max(., 0) changes nothing: no padded canvas, no bounds branch.
        it = np.int32 if out.size < 2 ** 31 else np.int64
        offi = np.arange(-rm, rm + 1, dtype=it)
        rows = ir.astype(it)[:, None] + offi
        cols = ic.astype(it)[:, None] + offi
        gy *= (rows >= 0) & (rows < h)
        gx *= (cols >= 0) & (cols < w)
        np.clip(rows, 0, h - 1, out=rows)
        np.clip(cols, 0, w - 1, out=cols)
        rows += (ch * h).astype(it)[:, None]  # channel offset
        rows *= w
        target = out if out.flags.c_contiguous else np.zeros_like(out)
        flat = target.reshape(-1)  # a view: writes land in ``target``
        # A loop over the T' future channels (contiguous slices), none over agents.
        for k, r in zip(present.tolist(), r_ch.tolist()):
            a, b = starts[k], starts[k] + counts[k]
            sl = slice(rm - r, rm + r + 1)
            vals = gy[a:b, sl][:, :, None] * gx[a:b, sl][:, None, :]  # (P, S, S) separable
            idx = rows[a:b, sl][:, :, None] + cols[a:b, sl][:, None, :]
            np.maximum.at(flat, idx.ravel(), vals.astype(np.uint8).ravel())
        if target is not out:
            np.maximum(out, target, out=out)
