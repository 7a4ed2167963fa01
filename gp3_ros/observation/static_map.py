"""The static map of a town, rasterised once into a bit-packed, tiled uint8 raster.

Why: the context masks (road, lane boundaries) never change during an episode, so they are drawn
once per town (from the ``.net.xml`` via sumolib) and each step only crops them with ONE
``cv2.warpAffine(INTER_NEAREST)`` on the packed raster (nearest keeps the bits intact). One byte
holds every layer (one bit each, see ``LAYER_BITS``).

Memory is bounded for large maps: the raster is cut into square tiles, all-zero tiles are not
stored at all, and the others are kept PNG-compressed (a binary tile compresses to a few KiB) and
decoded on demand into an LRU of at most ``max_decoded_mb``. A highway several km long therefore
costs the compressed size plus the LRU, never the full ``width x height`` raster.

Rasters are cached on disk under ``cache_dir()/bev_maps`` keyed by the net file's hash and the
rasterisation config (atomic write) and memoised in the process.

Raster pixel convention (shared with ``bev.py``): pixel centres at integer coordinates (OpenCV's),
``u = (x - x_min) * ppm - 0.5`` (column), ``v = (y_max - y) * ppm - 0.5`` (row, north up).
"""

from __future__ import annotations

import hashlib
import json
import threading
from collections import OrderedDict
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from gp3_ros.core.config import param
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.files import write_atomic
from gp3_ros.rules.road_index import offset_polyline  # the one lane-border offset
from gp3_ros.core.paths import cache_dir
from gp3_ros.observation.bev import cv2_thickness
from gp3_ros.rules.road_index import RoadIndex, is_road_lane

# One bit per layer in the packed raster.
LAYER_BITS = {
    "road": 0,  # drivable: RoadIndex.drivable, the area the layout-collision test uses
    "lane_solid": 1,  # solid lane boundaries: road edges and the centre line between directions
    "lane_broken": 2,  # broken (dashed) boundaries between adjacent same-direction vehicle lanes
    "sidewalk": 3,  # sidewalks and walking areas (pedestrian-only surfaces)
    "crossing": 4,  # pedestrian crossings (they lie on the road)
}
FORMAT_VERSION = 4
_SHIFT = 3  # fixed-point bits for cv2 drawing (1/8 px accuracy)


@dataclass
class StaticMapConfig:
    lane_marking_width_m: float = param(0.6, "drawn width of a lane marking (m; 3 px at 5 px/m "
                                        "stays connected when the crop rotates)",
                                        lo=0.01, hi=2.0)
    dash_length_m: float = param(3.0, "length of one dash of a broken lane boundary (m)",
                                 lo=0.1, hi=50.0)
    dash_gap_m: float = param(3.0, "gap between dashes of a broken lane boundary (m)",
                              lo=0.1, hi=50.0)
    tile_px: int = param(512, "side of one raster tile (px); empty tiles are not stored",
                         lo=64, hi=8192)
    max_decoded_mb: float = param(64.0, "LRU budget of decoded tiles in memory (MiB)",
                                  lo=1.0, hi=65536.0)
    margin_m: float = param(5.0, "margin around the network's bounding box (m)", lo=0.0, hi=1000.0)


def _file_hash(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:16]


def split_polyline(pts: np.ndarray, max_len: float = 50.0) -> list[np.ndarray]:
    """Cut a polyline into pieces of at most ``max_len`` metres (sharing their end points), so
    that each piece's bounding box is small: a tile then only draws the pieces that touch it."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= max_len:
        return [pts]
    cuts = np.arange(0.0, s[-1], max_len)[1:]
    out = []
    start = 0.0
    for end in list(cuts) + [s[-1]]:
        inner = (s > start) & (s < end)
        xs = np.concatenate([[start], s[inner], [end]])
        out.append(np.stack([np.interp(xs, s, pts[:, 0]), np.interp(xs, s, pts[:, 1])], axis=1))
        start = end
    return out


def _dashes(pts: np.ndarray, on: float, off: float) -> list[np.ndarray]:
    """Split a polyline into dashes of ``on`` metres separated by ``off`` metres."""
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    out = []
    start = 0.0
    while start < total:
        end = min(start + on, total)
        inner = (s > start) & (s < end)
        xs = np.concatenate([[start], s[inner], [end]])
        piece = np.stack([np.interp(xs, s, pts[:, 0]), np.interp(xs, s, pts[:, 1])], axis=1)
        out.append(piece)
        start += on + off
    return out


@dataclass
class _Geometry:
    """World-frame geometry of a net, grouped by how it is drawn."""

    junctions: list[np.ndarray]  # road polygons
    walkingareas: list[np.ndarray]  # erased from road, drawn as sidewalk
    vehicle_lanes: list[np.ndarray]  # road polygons (drawn after the erase)
    sidewalks: list[np.ndarray]  # sidewalk polygons
    crossings: list[np.ndarray]
    solid: list[np.ndarray]  # polylines
    broken: list[np.ndarray]  # polylines (already dashed)
    bbox: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max
    road: object = None  # shapely (Multi)Polygon: RoadIndex.drivable (the road layer)


def _lane_polygon(shape: np.ndarray, width: float) -> np.ndarray:
    return np.concatenate([offset_polyline(shape, width / 2),
                           offset_polyline(shape, -width / 2)[::-1]])


def read_geometry(net_path: Path, config: StaticMapConfig) -> _Geometry:
    """Parse the net with sumolib into polygons and polylines (world frame). The road layer is
    the rules' drivable area itself (``RoadIndex.drivable``): one definition of "road" for the
    BEV and the layout-collision test (``road_index.is_road_lane``: bus lanes are road too)."""
    index = RoadIndex.from_net(net_path)
    net = index.net
    g = _Geometry([], [], [], [], [], [], [], (0.0, 0.0, 0.0, 0.0), road=index.drivable)

    def is_vehicle(lane) -> bool:
        return is_road_lane(lane)

    for node in net.getNodes():
        if node.getType() == "internal":
            continue
        shape = np.asarray(node.getShape(), float)
        if len(shape) >= 3:
            g.junctions.append(shape)
    for edge in net.getEdges():
        fn = edge.getFunction()
        lanes = edge.getLanes()
        for lane in lanes:
            shape = np.asarray(lane.getShape(), float)
            if len(shape) < 2:
                continue
            if fn == "walkingarea":
                if len(shape) >= 3:
                    g.walkingareas.append(shape)
                continue
            polys = [_lane_polygon(piece, lane.getWidth()) for piece in split_polyline(shape)]
            if fn == "crossing":
                g.crossings.extend(polys)
            elif is_vehicle(lane):
                g.vehicle_lanes.extend(polys)
            elif lane.allows("pedestrian"):
                g.sidewalks.extend(polys)
        if fn in ("internal", "crossing", "walkingarea"):
            continue
        veh = [ln for ln in sorted(lanes, key=lambda ln: ln.getIndex()) if is_vehicle(ln)]
        for i, lane in enumerate(veh):
            shape = np.asarray(lane.getShape(), float)
            if len(shape) < 2:
                continue
            w = lane.getWidth()
            if i == 0:  # rightmost vehicle lane: road edge (or kerb towards the sidewalk)
                g.solid.extend(split_polyline(offset_polyline(shape, -w / 2)))
            left = offset_polyline(shape, w / 2)
            if i == len(veh) - 1:  # leftmost: edge / centre line between directions
                g.solid.extend(split_polyline(left))
            elif veh[i + 1].getIndex() == lane.getIndex() + 1:
                g.broken.extend(_dashes(left, config.dash_length_m, config.dash_gap_m))
            else:  # a non-vehicle lane in between (e.g. a bike lane): solid
                g.solid.extend(split_polyline(left))
    if not (g.vehicle_lanes or g.junctions):
        raise InputError(f"net {net_path}: has no vehicle lanes to rasterise")
    # The drawn geometry's own extent (the net's convBoundary omits lane widths and sidewalks).
    pts = np.concatenate(g.junctions + g.walkingareas + g.vehicle_lanes + g.sidewalks
                         + g.crossings)
    g.bbox = (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()),
              float(pts[:, 1].max()))
    return g


class StaticMap:
    """Bit-packed, tiled raster of one town's static layers (see module docstring)."""

    _memo: dict[tuple[str, str, float], "StaticMap"] = {}
    _memo_lock = threading.Lock()

    def __init__(self, px_per_m: float, x_min: float, y_max: float, shape: tuple[int, int],
                 tile_px: int, tile_rc: np.ndarray, tile_png: list[bytes], max_decoded_mb: float,
                 name: str = ""):
        self.px_per_m = float(px_per_m)
        self.x_min = float(x_min)
        self.y_max = float(y_max)
        self.shape = (int(shape[0]), int(shape[1]))  # raster rows, cols
        self.tile_px = int(tile_px)
        self.name = name
        self._png = {(int(r), int(c)): b for (r, c), b in zip(tile_rc, tile_png)}
        self._lru: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()
        self._lru_cap = max(4, int(max_decoded_mb * 2 ** 20 // (tile_px * tile_px)))
        # Small maps (the whole raster within the budget) are decoded once into one array, so
        # that a crop is a single warpAffine on it with no window assembly.
        self._dense: np.ndarray | None = None
        self._dense_ok = self.shape[0] * self.shape[1] <= max_decoded_mb * 2 ** 20

    # ----------------------------------------------------------------------------- construction
    @classmethod
    def from_net(cls, net_path: str | Path, config: StaticMapConfig | None = None,
                 px_per_m: float = 5.0, use_cache: bool = True) -> "StaticMap":
        """The raster of ``net_path`` at ``px_per_m``: memoised, else disk cache, else drawn."""
        config = config or StaticMapConfig()
        if not px_per_m > 0:
            raise ConfigError(f"bev.px_per_m = {px_per_m!r} must be > 0")
        path = Path(net_path)
        if not path.is_file():
            raise InputError(f"net {path}: file does not exist")
        cfg = {**asdict(config), "px_per_m": float(px_per_m), "format": FORMAT_VERSION}
        cfg.pop("max_decoded_mb")  # memory budget does not change the raster
        key = _file_hash(path) + "_" + hashlib.sha256(
            json.dumps(cfg, sort_keys=True).encode()).hexdigest()[:12]
        memo_key = (str(path.resolve()), key, config.max_decoded_mb)
        with cls._memo_lock:
            if memo_key in cls._memo:
                return cls._memo[memo_key]
        smap = None
        cache_file = None
        if use_cache:
            cache_file = cache_dir() / "bev_maps" / f"{path.name.split('.')[0]}_{key}.npz"
            if cache_file.is_file():
                try:
                    smap = cls._load(cache_file, config, path.name)
                except Exception:  # a corrupt cache entry is rebuilt, never trusted
                    smap = None
        if smap is None:
            smap = cls.rasterise(read_geometry(path, config), config, px_per_m, path.name)
            if cache_file is not None:
                smap._save(cache_file)
        with cls._memo_lock:
            cls._memo[memo_key] = smap
        return smap

    @classmethod
    def rasterise(cls, geom: _Geometry, config: StaticMapConfig, px_per_m: float,
                  name: str = "") -> "StaticMap":
        """Draw every layer tile by tile (peak memory: a few tiles, whatever the map size)."""
        # cv2: loaded on first use, not when this module is imported
        import cv2

        ppm = float(px_per_m)
        m = config.margin_m
        x_min, y_min = geom.bbox[0] - m, geom.bbox[1] - m
        x_max, y_max = geom.bbox[2] + m, geom.bbox[3] + m
        rows = int(np.ceil((y_max - y_min) * ppm))
        cols = int(np.ceil((x_max - x_min) * ppm))
        tp = config.tile_px
        scale = float(1 << _SHIFT)

        def to_px(shapes: list[np.ndarray]) -> tuple[list[np.ndarray], np.ndarray]:
            px = [np.stack([(s[:, 0] - x_min) * ppm - 0.5, (y_max - s[:, 1]) * ppm - 0.5], 1)
                  for s in shapes]
            bb = (np.array([[p[:, 0].min(), p[:, 1].min(), p[:, 0].max(), p[:, 1].max()]
                            for p in px]) if px else np.zeros((0, 4)))
            return px, bb

        groups = {k: to_px(getattr(geom, k)) for k in
                  ("junctions", "walkingareas", "vehicle_lanes", "sidewalks", "crossings",
                   "solid", "broken")}

        line_px = cv2_thickness(config.lane_marking_width_m * ppm)
        pad = line_px + 2

        def select(kind: str, r0: int, c0: int) -> list[np.ndarray]:
            px, bb = groups[kind]
            if not px:
                return []
            hit = ((bb[:, 2] >= c0 - pad) & (bb[:, 0] <= c0 + tp + pad)
                   & (bb[:, 3] >= r0 - pad) & (bb[:, 1] <= r0 + tp + pad))
            off = np.array([c0, r0], float)
            return [np.rint((px[i] - off) * scale).astype(np.int32) for i in np.flatnonzero(hit)]

        def fill(img: np.ndarray, polys: list[np.ndarray], value: int) -> None:
            # One fillPoly per polygon: a single call for many fills with the even-odd rule
            # and overlapping polygons (internal lanes in a junction) would cut holes.
            for poly in polys:
                cv2.fillPoly(img, [poly], value, cv2.LINE_8, _SHIFT)

        def fill_area(img: np.ndarray, area, r0: int, c0: int) -> None:
            """Fill a shapely area clipped to the tile: each polygon's outline and holes in one
            fillPoly call (even-odd), so holes stay holes."""
            # shapely: loaded on first use, not when this module is imported
            import shapely

            p0 = pad / ppm
            xa = x_min + (c0 - 0.5) / ppm - p0
            xb = x_min + (c0 + tp + 0.5) / ppm + p0
            ya = y_max - (r0 + tp + 0.5) / ppm - p0
            yb = y_max - (r0 - 0.5) / ppm + p0
            part = shapely.clip_by_rect(area, xa, ya, xb, yb)
            if part.is_empty:
                return
            off = np.array([c0, r0], float)
            for poly in getattr(part, "geoms", [part]):
                if poly.geom_type != "Polygon" or poly.is_empty:
                    continue
                rings = [np.asarray(poly.exterior.coords)] + \
                    [np.asarray(r.coords) for r in poly.interiors]
                px = [np.rint((np.stack([(r[:, 0] - x_min) * ppm - 0.5,
                                         (y_max - r[:, 1]) * ppm - 0.5], 1) - off) * scale
                              ).astype(np.int32) for r in rings]
                cv2.fillPoly(img, px, 1, cv2.LINE_8, _SHIFT)

        tile_rc, tile_png = [], []
        for tr in range(0, (rows + tp - 1) // tp):
            for tc in range(0, (cols + tp - 1) // tp):
                r0, c0 = tr * tp, tc * tp
                sel = {k: select(k, r0, c0) for k in groups}
                if not any(sel.values()):
                    continue  # nothing near this tile: not stored (most of a long highway's box)
                layers = {k: np.zeros((tp, tp), np.uint8) for k in LAYER_BITS}
                road = layers["road"]
                if geom.road is not None:
                    fill_area(road, geom.road, r0, c0)
                else:  # geometry without a drivable area (tests): junctions, then lanes
                    fill(road, sel["junctions"], 1)
                    fill(road, sel["walkingareas"], 0)
                    fill(road, sel["vehicle_lanes"], 1)
                fill(layers["sidewalk"], sel["walkingareas"], 1)
                fill(layers["sidewalk"], sel["sidewalks"], 1)
                fill(layers["crossing"], sel["crossings"], 1)
                if sel["solid"]:
                    cv2.polylines(layers["lane_solid"], sel["solid"], False, 1, line_px,
                                  cv2.LINE_8, _SHIFT)
                if sel["broken"]:
                    cv2.polylines(layers["lane_broken"], sel["broken"], False, 1, line_px,
                                  cv2.LINE_8, _SHIFT)
                # Close 1-px slivers where junction and lane polygons meet (pure rounding).
                cv2.morphologyEx(road, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8), dst=road)
                packed = np.zeros((tp, tp), np.uint8)
                for k, bit in LAYER_BITS.items():
                    packed |= layers[k] << bit
                if not packed.any():
                    continue
                ok, buf = cv2.imencode(".png", packed)
                assert ok
                tile_rc.append((tr, tc))
                tile_png.append(buf.tobytes())
        return cls(ppm, x_min, y_max, (rows, cols), tp,
                   np.array(tile_rc, np.int64).reshape(-1, 2), tile_png, config.max_decoded_mb,
                   name)

    # ------------------------------------------------------------------------------- disk cache
    def _save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        keys = sorted(self._png)
        blobs = [self._png[k] for k in keys]
        lengths = np.array([len(b) for b in blobs], np.int64)
        data = np.frombuffer(b"".join(blobs), np.uint8) if blobs else np.zeros(0, np.uint8)
        meta = np.array([self.px_per_m, self.x_min, self.y_max, self.shape[0], self.shape[1],
                         self.tile_px, FORMAT_VERSION], np.float64)
        write_atomic(path, lambda f: np.savez(f, meta=meta, tile_rc=np.array(
            keys, np.int64).reshape(-1, 2), lengths=lengths, data=data))

    @classmethod
    def _load(cls, path: Path, config: StaticMapConfig, name: str) -> "StaticMap":
        with np.load(path, allow_pickle=False) as z:
            meta, rc, lengths, data = z["meta"], z["tile_rc"], z["lengths"], z["data"]
        if int(meta[6]) != FORMAT_VERSION:
            raise ValueError("stale format")
        ends = np.cumsum(lengths)
        blobs = [data[e - n:e].tobytes() for e, n in zip(ends, lengths)]
        return cls(meta[0], meta[1], meta[2], (int(meta[3]), int(meta[4])), int(meta[5]), rc,
                   blobs, config.max_decoded_mb, name)

    # ---------------------------------------------------------------------------------- access
    @property
    def n_tiles(self) -> int:
        return len(self._png)

    @property
    def compressed_bytes(self) -> int:
        return sum(len(b) for b in self._png.values())

    def _tile(self, r: int, c: int) -> np.ndarray | None:
        t = self._lru.get((r, c))
        if t is not None:
            self._lru.move_to_end((r, c))
            return t
        blob = self._png.get((r, c))
        if blob is None:
            return None
        # cv2: loaded on first use, not when this module is imported
        import cv2

        t = cv2.imdecode(np.frombuffer(blob, np.uint8), cv2.IMREAD_UNCHANGED)
        self._lru[(r, c)] = t
        if len(self._lru) > self._lru_cap:
            self._lru.popitem(last=False)
        return t

    def dense(self) -> np.ndarray | None:
        """The whole packed raster as one array if it fits ``max_decoded_mb``, else None."""
        if self._dense is None and self._dense_ok:
            full = np.zeros(self.shape, np.uint8)
            tp = self.tile_px
            for (tr, tc) in self._png:
                t = self._tile(tr, tc)
                r1, c1 = min(self.shape[0], (tr + 1) * tp), min(self.shape[1], (tc + 1) * tp)
                full[tr * tp:r1, tc * tp:c1] = t[:r1 - tr * tp, :c1 - tc * tp]
            self._lru.clear()
            self._dense = full
        return self._dense

    def window(self, r0: int, c0: int, rows: int, cols: int) -> np.ndarray:
        """Packed raster rows ``r0:r0+rows``, cols ``c0:c0+cols`` (zeros outside the map)."""
        out = np.zeros((rows, cols), np.uint8)
        tp = self.tile_px
        for tr in range(max(r0, 0) // tp, (r0 + rows - 1) // tp + 1):
            for tc in range(max(c0, 0) // tp, (c0 + cols - 1) // tp + 1):
                t = self._tile(tr, tc)
                if t is None:
                    continue
                ar0, ac0 = max(r0, tr * tp), max(c0, tc * tp)
                ar1, ac1 = min(r0 + rows, (tr + 1) * tp), min(c0 + cols, (tc + 1) * tp)
                if ar1 <= ar0 or ac1 <= ac0:
                    continue
                out[ar0 - r0:ar1 - r0, ac0 - c0:ac1 - c0] = \
                    t[ar0 - tr * tp:ar1 - tr * tp, ac0 - tc * tp:ac1 - tc * tp]
        return out

    def world_to_raster(self) -> np.ndarray:
        """2x3 affine matrix: world (x, y) -> raster (col, row), pixel centres at integers."""
        p = self.px_per_m
        return np.array([[p, 0.0, -self.x_min * p - 0.5], [0.0, -p, self.y_max * p - 0.5]])

    def layer(self, name: str) -> np.ndarray:
        """A whole layer as a 0/1 array (tests and figures only: allocates the full raster)."""
        bit = LAYER_BITS[name]
        full = self.dense()
        full = self.window(0, 0, *self.shape) if full is None else full
        return (full >> bit) & 1
