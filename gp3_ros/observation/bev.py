"""The ego-centred BEV crop: one affine transform world -> crop per step, static and dynamic layers.

Crop frame: heading up, ``width_px x height_px`` at ``px_per_m``, the ego box centre at column
``width_px // 2`` and row ``height_px - ego_from_bottom_m * px_per_m`` (Roach: 192 x 192, 5 px/m,
40 px from the bottom). Pixel centres sit at integer coordinates (OpenCV's convention), so a point
``f`` metres ahead of the ego lands ``f * px_per_m`` rows above the ego pixel.

Static layers: one ``cv2.warpAffine(INTER_NEAREST, WARP_INVERSE_MAP)`` of the packed raster window
crops every layer at once; ``cv2.LUT`` unpacks a layer into a 0/255 mask. Dynamic layers: every
agent's four corners (all classes and past frames) are computed in one batched numpy expression in
crop pixels and converted to fixed point at once; each box is then one ``cv2.fillConvexPoly`` call
(one ``fillPoly`` for all would fill with the even-odd rule: overlapping boxes would cut holes into
each other); stop lines and the route with one ``cv2.polylines`` call per colour.

There is no ego channel (as in Roach): the ego is always at the same pixel with nearly the same
size, so a constant mask carries no information for the CNN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gp3_ros.core.config import param
from gp3_ros.core.errors import ConfigError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW

SHIFT = 3  # fixed-point bits for cv2 drawing: 1/8 px accuracy
_SCALE = float(1 << SHIFT)


@dataclass
class BevConfig:
    width_px: int = param(192, "crop width (px)", lo=8, hi=2048)
    height_px: int = param(192, "crop height (px)", lo=8, hi=2048)
    px_per_m: float = param(5.0, "resolution (px per metre)", lo=0.1, hi=100.0)
    ego_from_bottom_m: float = param(8.0, "distance of the ego box centre above the bottom edge "
                                     "(m)", lo=0.0, hi=1000.0)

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
        # Plain floats (a 2x3 matrix is cheaper without numpy dispatch).
        p, c, s = self.ppm, math.cos(yaw), math.sin(yaw)
        # forward f = dx c + dy s goes up (-row); left l = -dx s + dy c goes left (-col)
        a11, a12, a21, a22 = p * s, -p * c, -p * c, -p * s
        return np.array([[a11, a12, self.ego_col - (a11 * x + a12 * y)],
                         [a21, a22, self.ego_row - (a21 * x + a22 * y)]])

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
    (a11, a12, b1), (a21, a22, b2) = m.tolist()
    k = 1.0 / (a11 * a11 + a12 * a12)
    i11, i12, i21, i22 = a11 * k, a21 * k, a12 * k, a22 * k  # A^-1 = A^T / p^2
    return np.array([[i11, i12, -(i11 * b1 + i12 * b2)], [i21, i22, -(i21 * b1 + i22 * b2)]])


def compose(m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """The 2x3 affine ``m1 o m2`` (apply m2 first)."""
    (a, b, c), (d, e, f) = m1.tolist()
    (g, h, i), (j, k, l_) = m2.tolist()
    return np.array([[a * g + b * j, a * h + b * k, a * i + b * l_ + c],
                     [d * g + e * j, d * h + e * k, d * i + e * l_ + f]])


def crop_static(static_map, geom: BevGeometry, m_world_to_crop: np.ndarray) -> np.ndarray:
    """The packed static raster cropped to the BEV frame (H, W) uint8, one warpAffine."""
    # cv2: loaded on first use, not when this module is imported
    import cv2

    m = compose(static_map.world_to_raster(), invert_similarity(m_world_to_crop))  # crop->raster
    full = static_map.dense()
    if full is not None:  # small map: warp the whole raster (cost depends on the crop only)
        return cv2.warpAffine(full, m, (geom.width, geom.height),
                              flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    # Large map: assemble the raster window covering the crop's four corners (+1 px margin).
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


def fixed_px(px: np.ndarray) -> np.ndarray:
    """Public alias of the fixed-point conversion (callers cull to near the crop first)."""
    return _fixed(px)


def fill_fixed(img: np.ndarray, polys_fixed: np.ndarray, value: int = 255) -> None:
    """Fill convex polygons already in fixed point (N, V, 2) int32: one cv2 call per box.

    Not one ``cv2.fillPoly`` for all: it fills with the even-odd rule, so two overlapping boxes
    (a group of pedestrians, a queue of cars) would cut a hole into each other."""
    # cv2: loaded on first use, not when this module is imported
    import cv2

    v = int(value)
    for poly in polys_fixed:
        cv2.fillConvexPoly(img, poly, v, cv2.LINE_8, SHIFT)


def polylines_by_state(img: np.ndarray, seg_fixed: np.ndarray, state: np.ndarray,
                       thickness_px: int, values: dict[int, int]) -> None:
    """Fixed-point segments (M, 2, 2), one cv2.polylines per state; red drawn last (on top)."""
    # cv2: loaded on first use, not when this module is imported
    import cv2

    for st in (LIGHT_GREEN, LIGHT_YELLOW, LIGHT_RED):
        if st not in values:
            continue
        sel = state == st
        if sel.any():
            cv2.polylines(img, seg_fixed[sel], False, int(values[st]), thickness_px, cv2.LINE_8,
                          SHIFT)


class RouteCache:
    """The route's segment midpoints and reach, prepared once per route (it changes rarely)."""

    def __init__(self, width_m: float = 3.0) -> None:
        self.half_w = 0.5 * float(width_m)
        self._prep: tuple[np.ndarray, ...] = ()

    def get(self, route_xy: np.ndarray) -> tuple[np.ndarray, ...]:
        # Compared by content, not identity: an in-place edit of the caller's array is noticed.
        if not self._prep or self._prep[0].shape != route_xy.shape or \
                not np.array_equal(self._prep[0], route_xy):
            pts = np.array(route_xy, float)
            a, b = pts[:-1], pts[1:]
            reach = 0.5 * np.linalg.norm(b - a, axis=1) + self.half_w
            self._prep = (pts, 0.5 * (a + b), reach)
        return self._prep


def draw_route(img: np.ndarray, route_xy: np.ndarray, m: np.ndarray, cache: RouteCache,
               thickness_px: int, cull_center: np.ndarray, cull_radius_m: float,
               value: int = 255) -> None:
    """The mission route as a thick polyline: the runs of consecutive segments whose bounding
    circle reaches the crop's circle, in one cv2.polylines call (cv2 clips the rest)."""
    if route_xy.shape[0] < 2:
        return
    # cv2: loaded on first use, not when this module is imported
    import cv2

    pts, mid, reach = cache.get(route_xy)
    d = mid - cull_center
    seg = np.flatnonzero(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= (cull_radius_m + reach) ** 2)
    if seg.shape[0] == 0:
        return
    lo, hi = int(seg[0]), int(seg[-1]) + 2  # vertices lo .. hi - 1 cover every kept segment
    px = pts[lo:hi] @ m[:, :2].T + m[:, 2]
    np.clip(px, -1e5, 1e5, out=px)  # a km-long segment stays int32-safe in cv2's fixed point
    fx = _fixed(px)
    cut = np.flatnonzero(np.diff(seg) > 1)  # the route may leave the crop and come back
    if cut.shape[0] == 0:
        runs = [fx]
    else:
        starts = np.concatenate([[seg[0]], seg[cut + 1]]) - lo
        stops = np.concatenate([seg[cut], [seg[-1]]]) + 2 - lo
        runs = [fx[s0:s1] for s0, s1 in zip(starts.tolist(), stops.tolist())]
    cv2.polylines(img, runs, False, int(value), thickness_px, cv2.LINE_8, SHIFT)
