"""The ego-centred BEV crop: one affine transform world -> crop per step, static and dynamic layers.

Crop frame: heading up, ``width_px x height_px`` at ``px_per_m``, the ego box centre at column
``width_px // 2`` and row ``height_px - ego_from_bottom_m * px_per_m`` (Roach: 192 x 192, 5 px/m,
40 px from the bottom). Pixel centres sit at integer coordinates (OpenCV's convention), so a point
``f`` metres ahead of the ego lands ``f * px_per_m`` rows above the ego pixel.

Static layers: one ``cv2.warpAffine(INTER_NEAREST, WARP_INVERSE_MAP)`` of the packed raster window
crops every layer at once; ``cv2.LUT`` unpacks a layer into a 0/255 mask. Dynamic layers: every
agent's four corners are computed in one batched numpy expression in crop pixels and drawn with
one ``cv2.fillPoly`` call per class and frame; stop lines and the route with ``cv2.polylines``.

There is no ego channel (as in Roach): the ego is always at the same pixel with nearly the same
size, so a constant mask carries no information for the CNN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gp3_ros.core.config import param
from gp3_ros.core.errors import ConfigError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW, AgentArray, StopLines

SHIFT = 3  # fixed-point bits for cv2 drawing: 1/8 px accuracy
_SCALE = float(1 << SHIFT)


@dataclass
class BevConfig:
    width_px: int = param(192, "crop width (px)", lo=8, hi=2048)
    height_px: int = param(192, "crop height (px)", lo=8, hi=2048)
    px_per_m: float = param(5.0, "resolution (px per metre)", lo=0.1, hi=100.0)
    ego_from_bottom_m: float = param(8.0, "distance of the ego box centre above the bottom edge (m)",
                                     lo=0.0, hi=1000.0)

    def validate(self) -> None:
        if not self.px_per_m > 0:
            raise ConfigError(f"bev.px_per_m = {self.px_per_m!r} must be > 0")
        if self.ego_from_bottom_m * self.px_per_m >= self.height_px:
            raise ConfigError(f"bev.ego_from_bottom_m = {self.ego_from_bottom_m!r} puts the ego "
                              f"outside the {self.height_px} px high crop")


class BevGeometry:
    """The world <-> crop pixel mapping for a given ego pose."""

    def __init__(self, config: BevConfig):
        self.config = config
        self.width = config.width_px
        self.height = config.height_px
        self.ppm = config.px_per_m
        self.ego_col = float(config.width_px // 2)
        self.ego_row = float(config.height_px) - config.ego_from_bottom_m * config.px_per_m
        # Radius (m) around the ego that covers the whole crop: used to cull agents cheaply.
        corners = np.array([[0, 0], [self.width, 0], [0, self.height], [self.width, self.height]],
                           float)
        self.radius_m = float(np.max(np.hypot(corners[:, 0] - self.ego_col,
                                              corners[:, 1] - self.ego_row))) / self.ppm

    @property
    def ego_pixel(self) -> tuple[float, float]:
        """(col, row) of the ego box centre."""
        return self.ego_col, self.ego_row

    def world_to_crop(self, x: float, y: float, yaw: float) -> np.ndarray:
        """2x3 matrix mapping world (x, y, 1) to crop (col, row) for an ego at (x, y, yaw)."""
        p, c, s = self.ppm, np.cos(yaw), np.sin(yaw)
        # forward f = dx c + dy s goes up (-row); left l = -dx s + dy c goes left (-col)
        a = np.array([[p * s, -p * c], [-p * c, -p * s]])
        b = np.array([self.ego_col, self.ego_row]) - a @ np.array([x, y])
        return np.concatenate([a, b[:, None]], axis=1)

    def crop_to_world(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Inverse of :meth:`world_to_crop` (2x3); the linear part is p * orthonormal."""
        return invert_similarity(self.world_to_crop(x, y, yaw))

    @staticmethod
    def apply(m: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Apply a 2x3 affine matrix to points (..., 2)."""
        return xy @ m[:, :2].T + m[:, 2]


def cv2_thickness(width_px: float) -> int:
    """cv2 ``thickness`` that draws a line about ``width_px`` wide (cv2 draws t + 1 px for even t,
    t + 2 for odd t >= 3: measured), at least 1 px."""
    return max(1, int(round(width_px)) - 1)


def invert_similarity(m: np.ndarray) -> np.ndarray:
    """Inverse of a 2x3 affine whose linear part is a scaled orthonormal matrix (A A^T = p^2 I)."""
    a = m[:, :2]
    a_inv = a.T / (a[0, 0] ** 2 + a[0, 1] ** 2)
    return np.concatenate([a_inv, (-a_inv @ m[:, 2])[:, None]], axis=1)


def crop_static(static_map, geom: BevGeometry, m_world_to_crop: np.ndarray) -> np.ndarray:
    """The packed static raster cropped to the BEV frame (H, W) uint8, one warpAffine."""
    import cv2

    m_crop_to_world = invert_similarity(m_world_to_crop)
    w2r = static_map.world_to_raster()
    # crop -> raster: compose (affine o affine)
    m = np.empty((2, 3))
    m[:, :2] = w2r[:, :2] @ m_crop_to_world[:, :2]
    m[:, 2] = w2r[:, :2] @ m_crop_to_world[:, 2] + w2r[:, 2]
    full = static_map.dense()
    if full is not None:  # small map: warp the whole raster (cost depends on the crop only)
        return cv2.warpAffine(full, m, (geom.width, geom.height),
                              flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    # Large map: assemble the raster window covering the crop's four corners (+1 px for nearest rounding).
    corners = np.array([[-0.5, -0.5], [geom.width - 0.5, -0.5], [-0.5, geom.height - 0.5],
                        [geom.width - 0.5, geom.height - 0.5]])
    rc = corners @ m[:, :2].T + m[:, 2]
    c0, r0 = int(np.floor(rc[:, 0].min())) - 1, int(np.floor(rc[:, 1].min())) - 1
    c1, r1 = int(np.ceil(rc[:, 0].max())) + 2, int(np.ceil(rc[:, 1].max())) + 2
    win = static_map.window(r0, c0, r1 - r0, c1 - c0)
    m[0, 2] -= c0
    m[1, 2] -= r0
    return cv2.warpAffine(win, m, (geom.width, geom.height),
                          flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _fixed(px: np.ndarray) -> np.ndarray:
    """Crop pixels -> cv2 fixed-point int32. Callers cull to near the crop first (no overflow)."""
    return np.rint(px * _SCALE).astype(np.int32)


def agent_corners_px(agents: AgentArray, m: np.ndarray, min_length_m: float, min_width_m: float,
                     cull_center: np.ndarray, cull_radius_m: float) -> np.ndarray:
    """(N', 4, 2) float crop-pixel corners of the agents that can touch the crop (batched)."""
    if len(agents) == 0:
        return np.zeros((0, 4, 2))
    half_l = np.maximum(agents.length, min_length_m) * 0.5
    half_w = np.maximum(agents.width, min_width_m) * 0.5
    d = agents.xy - cull_center
    keep = (d[:, 0] ** 2 + d[:, 1] ** 2) <= (cull_radius_m + np.hypot(half_l, half_w)) ** 2
    if not keep.all():
        agents_xy, yaw, half_l, half_w = agents.xy[keep], agents.yaw[keep], half_l[keep], half_w[keep]
    else:
        agents_xy, yaw = agents.xy, agents.yaw
    c, s = np.cos(yaw), np.sin(yaw)
    fwd = np.stack([c * half_l, s * half_l], axis=1)  # (N, 2)
    left = np.stack([-s * half_w, c * half_w], axis=1)
    sign_f = np.array([1.0, 1.0, -1.0, -1.0])[None, :, None]
    sign_l = np.array([1.0, -1.0, -1.0, 1.0])[None, :, None]
    corners = agents_xy[:, None, :] + sign_f * fwd[:, None, :] + sign_l * left[:, None, :]
    return corners @ m[:, :2].T + m[:, 2]


def fixed_px(px: np.ndarray) -> np.ndarray:
    """Public alias of the fixed-point conversion (callers cull to near the crop first)."""
    return _fixed(px)


def fill_fixed(img: np.ndarray, polys_fixed: np.ndarray, value: int = 255) -> None:
    """Fill polygons already in fixed point (N, V, 2) int32 with one cv2 call."""
    import cv2

    cv2.fillPoly(img, polys_fixed, int(value), cv2.LINE_8, SHIFT)


def polylines_by_state(img: np.ndarray, seg_fixed: np.ndarray, state: np.ndarray,
                       thickness_px: int, values: dict[int, int]) -> None:
    """Fixed-point segments (M, 2, 2), one cv2.polylines per state; red drawn last (on top)."""
    import cv2

    for st in (LIGHT_GREEN, LIGHT_YELLOW, LIGHT_RED):
        if st not in values:
            continue
        sel = state == st
        if sel.any():
            cv2.polylines(img, seg_fixed[sel], False, int(values[st]), thickness_px, cv2.LINE_8,
                          SHIFT)


def draw_boxes(img: np.ndarray, corners_px: np.ndarray, value: int = 255) -> None:
    """Fill the boxes (N, 4, 2 crop px) into ``img`` with one cv2 call."""
    if corners_px.shape[0]:
        import cv2

        cv2.fillPoly(img, _fixed(corners_px), int(value), cv2.LINE_8, SHIFT)


def draw_stop_lines(img: np.ndarray, lines: StopLines, m: np.ndarray, thickness_px: int,
                    values: dict[int, int], cull_center: np.ndarray | None = None,
                    cull_radius_m: float = np.inf) -> None:
    """Stop lines as thick segments, one cv2 call per state; red is drawn last (on top)."""
    if len(lines) == 0:
        return
    import cv2

    segments, state = lines.segments, lines.state
    if cull_center is not None:
        d = segments[:, 0] - cull_center
        near = (d[:, 0] ** 2 + d[:, 1] ** 2) <= cull_radius_m ** 2
        if not near.any():
            return
        segments, state = segments[near], state[near]
    seg = _fixed(segments @ m[:, :2].T + m[:, 2])
    for st in (LIGHT_GREEN, LIGHT_YELLOW, LIGHT_RED):
        if st not in values:
            continue
        sel = state == st
        if sel.any():
            cv2.polylines(img, seg[sel], False, int(values[st]), thickness_px, cv2.LINE_8, SHIFT)


class RouteCache:
    """The route as square-capped quads of the drawn width, prepared once per route (the route
    changes rarely); each step culls them and fills the survivors with ONE cv2.fillPoly."""

    def __init__(self, width_m: float = 3.0) -> None:
        self.half_w = 0.5 * float(width_m)
        self._key: tuple | None = None
        self._prep: tuple[np.ndarray, ...] = ()

    def get(self, route_xy: np.ndarray) -> tuple[np.ndarray, ...]:
        # Keyed by content (a hash of the bytes), not identity: an in-place edit is noticed.
        key = (route_xy.shape, hash(route_xy.tobytes()))
        if key != self._key:
            a, b = route_xy[:-1], route_xy[1:]
            ab = b - a
            length = np.linalg.norm(ab, axis=1)
            ok = length > 1e-6
            a, b, ab, length = a[ok], b[ok], ab[ok], length[ok]
            u = ab / length[:, None] * self.half_w  # along, half width long
            n = np.stack([-u[:, 1], u[:, 0]], axis=1)  # left normal, half width long
            # Square caps (extended by half a width) close the joins of turning segments.
            quads = np.stack([a - u + n, b + u + n, b + u - n, a - u - n], axis=1)
            self._prep = (quads, 0.5 * (a + b), 0.5 * length + self.half_w * 1.5)
            self._key = key
        return self._prep


def draw_route(img: np.ndarray, route_xy: np.ndarray, m: np.ndarray, cache: RouteCache,
               cull_center: np.ndarray, cull_radius_m: float, value: int = 255) -> None:
    """The mission route as a thick band: the segment quads whose bounding circle reaches the
    crop's circle, filled with one cv2 call (cv2 clips what lies outside)."""
    if route_xy.shape[0] < 2:
        return
    import cv2

    quads, mid, reach = cache.get(route_xy)
    d = mid - cull_center
    keep = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= (cull_radius_m + reach) ** 2
    if not keep.any():
        return
    px = quads[keep] @ m[:, :2].T + m[:, 2]
    np.clip(px, -1e5, 1e5, out=px)  # a km-long segment stays int32-safe in cv2's fixed point
    cv2.fillPoly(img, _fixed(px), int(value), cv2.LINE_8, SHIFT)
