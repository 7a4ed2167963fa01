"""Static road geometry of one SUMO network, indexed for the per-step rule checks.

``RoadIndex.from_net(net_path)`` reads a ``.net.xml`` once with sumolib (memoised per resolved path
and file modification time; its costly geometry, the area unions and the grade crossings, is kept
on disk per file hash under ``cache_dir()/road_index/``, so a second process starts in seconds on a
city network) and keeps what the infraction monitor, the assigned speed and the
route planner need every 0.1 s step as numpy arrays:

- ``lanes``: ``LaneInfo`` per lane id (shape, width, speed limit, edge, internal or not, whether it
  is a vehicle lane = allows vClass ``passenger``). Sidewalks, crossings and walking areas are
  kept too (``vehicle=False``) so that a lane id reported by SUMO can always be looked up.
- ``via_tls``: signalised internal via-lane -> ``(tls_id, link_index)``; ``via_stop``: via-lanes of
  stop-controlled links (state ``w`` into ``allway_stop``, ``s`` into ``priority_stop``) -> state.
  ``via_from``: via-lane -> incoming normal lane. Only the *first* internal lane of a connection
  is a via-lane; SUMO may chain further internal lanes behind it (internal junctions).
  ``vias_of_lane``: approach lane -> its signalised via-lanes; ``internal_link``: every internal
  lane of a vehicle connection -> (incoming lane, outgoing lane).
- ``light_lines`` (M, 2, 2): one stop-line segment per signalised *link* (several links of one
  incoming lane share the same segment), at the end of the incoming lane, perpendicular to it, one
  lane width long; ``light_tls`` (M,) tls ids, ``light_link`` (M,) link indices, ``light_via``
  and ``light_lane`` (M,) via-lane / incoming-lane ids. The world colours them with
  ``libsumo.trafficlight.getRedYellowGreenState(light_tls[i])[light_link[i]]``
  (see :func:`light_states_from_tls`). ``light_line_of_via`` maps a via-lane to its line.
- ``stop_sign_lines`` (K, 2, 2) with ``stop_via``, ``stop_lane``; ``stop_line_of_via``.
- ``on_drivable(xy (N, 2)) -> bool (N,)``: the road as SUMO drives it (:meth:`drivable`, one
  definition shared with the BEV road layer of ``observation/static_map.py``): every normal edge
  *as a whole*, from the right border of its rightmost road lane to the left border of its
  leftmost one (so real-world imports whose lanes are 3.3 m apart with 3.2 m widths leave no
  sliver between them), every road lane (normal ones extended 1 m into their junctions to close
  seams, internal ones buffered by half their width), plus each junction polygon minus its own
  walking areas. A *road lane* (:func:`is_road_lane`) allows any of ``ROAD_CLASSES`` (so bus and
  taxi lanes are road) on a normal or internal edge; sidewalks, bike-only lanes, crossings and
  walking areas are not. Exact point-in-polygon with shapely 2 ``contains_xy`` on the prepared
  union (about 10 us for the 4 ego corners on a town-sized union).
- ``pedestrian_exposed(xy)``: on a crossing or a normal vehicle lane (the pedestrian collision
  test shrinks the ego box by the kerb tolerance for people elsewhere).
- ``grade_crossings`` (G, 2): points where vehicle lanes cross without a shared junction (bridges
  of a flat network, e.g. a highway interchange); ``grade_separated(xy, yaw, ref_yaw)`` tells
  which agents near one of them cross the reference heading, i.e. are on the other level. The
  collision test and the v_assigned corridor ignore those.
- ``nearest_lane(xy, yaw)``: the vehicle lane whose centre line is nearest (ties inside several
  lanes, e.g. overlapping internal lanes, go to the one best aligned with ``yaw``), with the lane
  tangent at the projected point: used for wrong-way detection.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_atomic
from gp3_ros.core.paths import cache_dir
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW

VEHICLE_CLASS = "passenger"
#: Vehicle classes whose lanes are road surface (the drivable area and the BEV road layer).
ROAD_CLASSES = ("passenger", "private", "taxi", "bus", "coach", "delivery", "truck", "trailer",
                "emergency", "evehicle", "motorcycle")
#: SUMO link-state characters that forbid entering the junction (red, red-yellow, off-blocking).
RED_STATES = frozenset("rRu")
YELLOW_STATES = frozenset("yY")
#: The link-state character of a turn on red (``traffic_light_right_on_red``): stop, then go
#: when clear, as at a stop sign (SUMO's driver does exactly that).
STOP_ON_RED_STATE = "s"
_GRID_CELL_M = 20.0
#: Radius around a grade crossing (bridge) inside which crossing traffic is on another level.
GRADE_ZONE_M = 10.0
_SEAM_M = 1.0  # normal lanes are extended this far into their junctions for the drivable area
_STATE_LUT = np.full(256, LIGHT_GREEN, np.int8)
for _c in RED_STATES:
    _STATE_LUT[ord(_c)] = LIGHT_RED
for _c in YELLOW_STATES:
    _STATE_LUT[ord(_c)] = LIGHT_YELLOW


@dataclass
class LaneInfo:
    """One SUMO lane (vehicle lane or not)."""

    id: str
    edge: str
    index: int  # lane index on its edge (0 = rightmost)
    shape: np.ndarray  # (n, 2) centre line
    width: float
    speed: float  # speed limit, m/s
    length: float
    internal: bool  # internal junction lane (edge function "internal")
    vehicle: bool  # allows vClass "passenger"
    function: str  # sumolib edge function: "", "internal", "crossing", "walkingarea", "connector"
    road: bool = False  # road surface (is_road_lane: any of ROAD_CLASSES; bus lanes too)


def is_road_lane(lane, function: str = "") -> bool:
    """Is a sumolib lane road surface? It allows one of ``ROAD_CLASSES`` and lies on a normal or
    internal edge. The one definition of "road" for the layout test and the BEV road layer."""
    return function in ("", "normal", "internal") and any(lane.allows(c) for c in ROAD_CLASSES)


def offset_polyline(pts: np.ndarray, d: float) -> np.ndarray:
    """A polyline (P, 2) moved ``d`` metres to its left (negative: right), mitred joins capped
    at 2x (the way SUMO offsets lane borders from lane centre lines)."""
    seg = np.diff(pts, axis=0)
    length = np.linalg.norm(seg, axis=1, keepdims=True)
    seg = seg / np.maximum(length, 1e-9)
    normal = np.stack([-seg[:, 1], seg[:, 0]], axis=1)
    vn = np.empty_like(pts)
    vn[0], vn[-1] = normal[0], normal[-1]
    if len(pts) > 2:
        m = normal[:-1] + normal[1:]
        m /= np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-9)
        cos = np.sum(m * normal[1:], axis=1, keepdims=True)
        vn[1:-1] = m / np.maximum(cos, 0.5)
    return pts + d * vn


def _clean(pts: np.ndarray) -> np.ndarray:
    """Drop repeated points of a polyline."""
    if len(pts) < 2:
        return pts
    return pts[np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])]


def _junction_of_walkingarea(edge_id: str) -> str:
    """``':J_w0'`` -> ``'J'`` (SUMO names walking areas after their junction)."""
    return edge_id[1:edge_id.rfind("_w")] if edge_id.startswith(":") and "_w" in edge_id else ""


def link_state_to_light(ch: str) -> int:
    """One SUMO link-state character -> LIGHT_GREEN / LIGHT_YELLOW / LIGHT_RED."""
    if ch in RED_STATES:
        return LIGHT_RED
    if ch in YELLOW_STATES:
        return LIGHT_YELLOW
    return LIGHT_GREEN


def _segment_perpendicular(shape: np.ndarray, width: float) -> np.ndarray:
    """Stop line across the END of a lane centre line: perpendicular to its last segment."""
    end = shape[-1]
    k = len(shape) - 2
    d = shape[-1] - shape[k]
    while np.hypot(*d) < 1e-6 and k > 0:
        k -= 1
        d = shape[-1] - shape[k]
    n = np.hypot(*d)
    t = d / n if n > 1e-9 else np.array([1.0, 0.0])
    left = np.array([-t[1], t[0]])
    return np.stack([end + left * width / 2, end - left * width / 2])


class _SegmentGrid:
    """Uniform-grid hash of polyline segments for fast nearest-segment queries."""

    def __init__(self, a: np.ndarray, b: np.ndarray, owner: np.ndarray, cell: float, reach: float):
        self.a, self.b, self.owner, self.cell, self.reach = a, b, owner, cell, reach
        lo = np.minimum(a, b) - reach
        hi = np.maximum(a, b) + reach
        self.origin = lo.min(axis=0) if len(a) else np.zeros(2)
        c0 = np.floor((lo - self.origin) / cell).astype(np.int64)
        c1 = np.floor((hi - self.origin) / cell).astype(np.int64)
        buckets: dict[tuple[int, int], list[int]] = {}
        for i in range(len(a)):
            for cx in range(c0[i, 0], c1[i, 0] + 1):
                for cy in range(c0[i, 1], c1[i, 1] + 1):
                    buckets.setdefault((cx, cy), []).append(i)
        self.buckets = {k: np.asarray(v, np.int64) for k, v in buckets.items()}

    def candidates(self, p: np.ndarray) -> np.ndarray:
        c = np.floor((p - self.origin) / self.cell).astype(np.int64)
        return self.buckets.get((int(c[0]), int(c[1])), np.zeros(0, np.int64))


def _project_on_segments(p: np.ndarray, a: np.ndarray, b: np.ndarray):
    """Distance of point p to segments (a, b) and the projection parameter t in [0, 1]."""
    d = b - a
    l2 = np.maximum((d * d).sum(axis=1), 1e-12)
    t = np.clip(((p - a) * d).sum(axis=1) / l2, 0.0, 1.0)
    q = a + t[:, None] * d
    return np.hypot(*(p - q).T), t


class RoadIndex:
    """Lanes, signals, stop signs and the drivable area of one network (see module doc)."""

    _cache: dict[tuple[str, float], "RoadIndex"] = {}

    def __init__(self, net, net_path: Path, geometry_cache: Path | None = None):
        # shapely: loaded on first use, not when this module is imported
        import shapely
        from shapely.geometry import LineString, Polygon

        self.net = net
        self.net_path = net_path
        self.lanes: dict[str, LaneInfo] = {}
        for edge in net.getEdges(withInternal=True):
            fn = edge.getFunction() or ""
            for lane in edge.getLanes():
                shape = np.asarray(lane.getShape(), dtype=np.float64).reshape(-1, 2)
                self.lanes[lane.getID()] = LaneInfo(
                    id=lane.getID(), edge=edge.getID(), index=lane.getIndex(), shape=shape,
                    width=float(lane.getWidth()), speed=float(lane.getSpeed()),
                    length=float(lane.getLength()), internal=fn == "internal",
                    vehicle=bool(lane.allows(VEHICLE_CLASS)) and fn in ("", "internal"),
                    function=fn, road=is_road_lane(lane, fn))
        self.edge_lanes: dict[str, list[str]] = {}  # edge -> its vehicle lanes, by index
        for li in sorted(self.lanes.values(), key=lambda x: x.index):
            if li.vehicle:
                self.edge_lanes.setdefault(li.edge, []).append(li.id)
        if not any(li.vehicle and not li.internal for li in self.lanes.values()):
            raise InputError(f"{net_path}: the network has no lane for vClass '{VEHICLE_CLASS}'")

        # Connections: via-lane mapping for signalised and stop-controlled links.
        self.via_tls: dict[str, tuple[str, int]] = {}
        self.via_stop: dict[str, str] = {}
        self.via_from: dict[str, str] = {}
        self.via_dir: dict[str, str] = {}
        self.internal_link: dict[str, tuple[str, str]] = {}  # internal lane -> (from, to) lanes
        light_rows, stop_rows = [], []
        for lane_id, li in self.lanes.items():
            if not li.vehicle or li.internal:
                continue
            lane = net.getLane(lane_id)
            for c in lane.getOutgoing():
                via = c.getViaLaneID()
                if not via or via not in self.lanes or not self.lanes[via].vehicle:
                    continue
                if not c.getToLane().allows(VEHICLE_CLASS):
                    continue
                self.via_from[via] = lane_id
                self.via_dir[via] = c.getDirection()
                chain, v = [], via
                while v and v in self.lanes and self.lanes[v].internal and v not in chain:
                    chain.append(v)
                    outs = net.getLane(v).getOutgoing()
                    v = outs[0].getViaLaneID() if outs else ""
                for v in chain:
                    self.internal_link[v] = (lane_id, c.getToLane().getID())
                tls = c.getTLSID()
                seg = _segment_perpendicular(li.shape, li.width)
                if tls:
                    self.via_tls[via] = (tls, int(c.getTLLinkIndex()))
                    light_rows.append((seg, tls, int(c.getTLLinkIndex()), via, lane_id))
                state = c.getState()
                if state in ("w", "s"):
                    self.via_stop[via] = state
                    stop_rows.append((seg, via, lane_id))

        def seg_array(rows):
            return np.stack([r[0] for r in rows]) if rows else np.zeros((0, 2, 2))

        self.light_lines = seg_array(light_rows)
        self.light_tls = np.array([r[1] for r in light_rows], dtype=object)
        self.light_link = np.array([r[2] for r in light_rows], dtype=np.int64)
        self.light_via = np.array([r[3] for r in light_rows], dtype=object)
        self.light_lane = np.array([r[4] for r in light_rows], dtype=object)
        self.light_line_of_via = {r[3]: i for i, r in enumerate(light_rows)}
        self.vias_of_lane: dict[str, list[str]] = {}  # approach lane -> its signalised vias
        for r in light_rows:
            self.vias_of_lane.setdefault(r[4], []).append(r[3])
        self.stop_sign_lines = seg_array(stop_rows)
        self.stop_via = np.array([r[1] for r in stop_rows], dtype=object)
        self.stop_lane = np.array([r[2] for r in stop_rows], dtype=object)
        self.stop_line_of_via = {r[1]: i for i, r in enumerate(stop_rows)}
        self.tls_ids = sorted({r[1] for r in light_rows})
        self._tls_rows = {t: (np.flatnonzero(self.light_tls == t),
                              self.light_link[self.light_tls == t]) for t in self.tls_ids}
        self._joined_len, self._joined_pos = -1, np.zeros(0, np.int64)
        self._lane_segs: dict[str, tuple] = {}

        geometry = _load_geometry(geometry_cache)
        if geometry is None:
            geometry = {"drivable": self._drivable_area(net),
                        "pedestrian_exposed": self._pedestrian_exposed_area(),
                        "grade_crossings": self._find_grade_crossings(net)}
            _save_geometry(geometry_cache, geometry)
        self.drivable = geometry["drivable"]
        shapely.prepare(self.drivable)
        self.pedestrian_exposed_area = geometry["pedestrian_exposed"]
        shapely.prepare(self.pedestrian_exposed_area)

        # Segment grid of the vehicle lanes (normal and internal) for nearest_lane.
        a, b, owner = [], [], []
        self._lane_order: list[str] = []
        for li in self.lanes.values():
            if not li.vehicle or len(li.shape) < 2:
                continue
            k = len(self._lane_order)
            self._lane_order.append(li.id)
            a.append(li.shape[:-1])
            b.append(li.shape[1:])
            owner.append(np.full(len(li.shape) - 1, k, np.int64))
        self._seg_a = np.concatenate(a)
        self._seg_b = np.concatenate(b)
        self._seg_owner = np.concatenate(owner)
        self._lane_width = np.array([self.lanes[i].width for i in self._lane_order])
        self._grid = _SegmentGrid(self._seg_a, self._seg_b, self._seg_owner, _GRID_CELL_M,
                                  reach=_GRID_CELL_M / 2)
        self.grade_crossings = geometry["grade_crossings"]
        xmin, ymin, xmax, ymax = net.getBBoxXY()[0] + net.getBBoxXY()[1]
        self.bounds = (float(xmin), float(ymin), float(xmax), float(ymax))

    def _pedestrian_exposed_area(self):
        """Where a pedestrian is really in the cars' way: crossings and normal vehicle lanes.
        (SUMO places people on a walking area along paths that may cut across the corner of a
        junction's turning lanes; that is the kerb, not the carriageway.)"""
        # shapely: loaded on first use, not when this module is imported
        import shapely
        from shapely.geometry import LineString

        exposed = []
        for li in self.lanes.values():
            if len(li.shape) < 2 or not (li.function == "crossing" or
                                         (li.vehicle and not li.internal)):
                continue
            pts = li.shape[np.concatenate([[True], np.hypot(*np.diff(li.shape, axis=0).T)
                                           > 1e-6])]
            if len(pts) >= 2:
                exposed.append(LineString(pts).buffer(li.width / 2.0, cap_style="flat"))
        return shapely.union_all(exposed) if exposed else shapely.Polygon()

    def _drivable_area(self, net):
        """The road as SUMO drives it (module doc): whole edges, road lanes, junctions minus
        their own walking areas. Each junction only loses the walking areas named after it, so
        the cost grows linearly with the network (no difference against a city-wide union)."""
        # shapely: loaded on first use, not when this module is imported
        import shapely
        from shapely.geometry import LineString, Polygon

        pieces = []
        by_edge: dict[str, list[LaneInfo]] = {}
        for li in self.lanes.values():
            if not li.road:
                continue
            by_edge.setdefault(li.edge, []).append(li)
            pts = _clean(li.shape)
            if len(pts) < 2:
                continue
            if not li.internal:
                # Extend normal lanes into their junctions: closes the thin seams between a
                # lane's flat end and a junction polygon that meets it at an angle.
                t0 = (pts[0] - pts[1]) / np.hypot(*(pts[0] - pts[1]))
                t1 = (pts[-1] - pts[-2]) / np.hypot(*(pts[-1] - pts[-2]))
                pts = np.vstack([pts[0] + _SEAM_M * t0, pts, pts[-1] + _SEAM_M * t1])
            pieces.append(LineString(pts).buffer(li.width / 2.0, cap_style="flat",
                                                  join_style="round", quad_segs=4))
        # Whole edges: right border of the rightmost road lane to the left border of the
        # leftmost one, so no sliver stays between lanes whose spacing exceeds their widths.
        for edge_id, lanes in by_edge.items():
            if len(lanes) < 2 or lanes[0].internal:
                continue
            lo = min(lanes, key=lambda x: x.index)
            hi = max(lanes, key=lambda x: x.index)
            a, b = _clean(lo.shape), _clean(hi.shape)
            if len(a) < 2 or len(b) < 2:
                continue
            ring = np.vstack([offset_polyline(a, -lo.width / 2.0),
                              offset_polyline(b, hi.width / 2.0)[::-1]])
            poly = shapely.make_valid(Polygon(ring))
            if not poly.is_empty:
                pieces.append(poly)
        walks: dict[str, list] = {}
        for li in self.lanes.values():
            if li.function == "walkingarea" and len(li.shape) >= 3:
                w = shapely.make_valid(Polygon(li.shape))
                if not w.is_empty:
                    walks.setdefault(_junction_of_walkingarea(li.edge), []).append(w)
        for node in net.getNodes():
            shp = node.getShape()
            if shp is None or len(shp) < 3:
                continue
            poly = shapely.make_valid(Polygon(np.asarray(shp, dtype=np.float64)[:, :2]))
            if poly.is_empty:
                continue
            own = walks.get(node.getID())
            if own:
                poly = poly.difference(shapely.union_all(own))
            pieces.append(poly)
        area = shapely.union_all(pieces) if pieces else shapely.Polygon()
        # Keep only the areal part (unions of touching pieces may carry stray lines / points).
        if area.geom_type == "GeometryCollection":
            area = shapely.union_all([g for g in area.geoms
                                      if g.geom_type in ("Polygon", "MultiPolygon")])
        return area

    def _find_grade_crossings(self, net) -> np.ndarray:
        """(G, 2) points where two vehicle lanes cross without sharing a junction: bridges /
        underpasses of a flat (2-D) network."""
        # shapely: loaded on first use, not when this module is imported
        import shapely
        from shapely.geometry import LineString

        lines, nodes = [], []
        for li in self.lanes.values():
            if not li.vehicle or len(li.shape) < 2:
                continue
            edge = net.getEdge(li.edge)
            ends = {n.getID() for n in (edge.getFromNode(), edge.getToNode()) if n is not None}
            lines.append(LineString(li.shape))
            nodes.append(ends)
        if not lines:
            return np.zeros((0, 2))
        tree = shapely.STRtree(lines)
        a, b = tree.query(lines, predicate="crosses")
        pts = []
        for i, j in zip(a, b):
            if i >= j or nodes[i] & nodes[j]:
                continue
            inter = lines[i].intersection(lines[j])
            for g in getattr(inter, "geoms", [inter]):
                if g.geom_type == "Point":
                    pts.append((g.x, g.y))
        if not pts:
            return np.zeros((0, 2))
        # Merge the many lane-pair crossings of one bridge into points >= 2 m apart.
        pts_a = np.unique(np.round(np.asarray(pts), 0), axis=0)
        return pts_a

    def grade_separated(self, xy, yaw, ref_yaw, radius: float = GRADE_ZONE_M) -> np.ndarray:
        """bool (N,): agents at ``xy`` with heading ``yaw`` that are within ``radius`` of a
        grade crossing and cross the reference heading at more than 30 deg (so they are on the
        other level: their boxes may overlap ours in 2-D without touching)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if len(self.grade_crossings) == 0 or len(xy) == 0:
            return np.zeros(len(xy), bool)
        g = self.grade_crossings
        d2 = ((xy[:, None, :] - g[None, :, :]) ** 2).sum(-1).min(axis=1)
        crossing = np.abs(np.sin(np.asarray(yaw, dtype=np.float64) - ref_yaw)) > 0.5
        return (d2 < radius * radius) & crossing

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_net(cls, net_path: str | Path) -> "RoadIndex":
        """Read (once per path and modification time) and index a SUMO network."""
        p = Path(net_path).expanduser().resolve()
        if not p.is_file():
            raise InputError(f"net file {p} does not exist")
        key = (str(p), os.path.getmtime(p))
        hit = cls._cache.get(key)
        if hit is not None:
            return hit
        # sumolib: loaded on first use, not when this module is imported
        import sumolib

        try:
            net = sumolib.net.readNet(str(p), withInternal=True, withPedestrianConnections=True)
        except Exception as e:  # sumolib raises SAX/XML errors of various types
            raise InputError(f"{p}: not a readable SUMO network ({type(e).__name__}: "
                             f"{str(e).splitlines()[0] if str(e) else 'parse error'})") from None
        idx = cls(net, p, geometry_cache=_geometry_cache_path(p))
        cls._cache[key] = idx
        return idx

    # ------------------------------------------------------------------ queries
    def is_vehicle_lane(self, lane_id: str) -> bool:
        li = self.lanes.get(lane_id)
        return li is not None and li.vehicle

    def is_internal(self, lane_id: str) -> bool:
        li = self.lanes.get(lane_id)
        return li is not None and li.internal

    def on_drivable(self, xy: np.ndarray) -> np.ndarray:
        """bool (N,): is each point on the road (vehicle lanes + junctions, not sidewalks)?"""
        # shapely: loaded on first use, not when this module is imported
        import shapely

        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return shapely.contains_xy(self.drivable, xy[:, 0], xy[:, 1])

    def pedestrian_exposed(self, xy: np.ndarray) -> np.ndarray:
        """bool (N,): is each point on a crossing or a normal vehicle lane (where a pedestrian
        is in the cars' way), as opposed to sidewalks, walking areas and junction corners?"""
        # shapely: loaded on first use, not when this module is imported
        import shapely

        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return shapely.contains_xy(self.pedestrian_exposed_area, xy[:, 0], xy[:, 1])

    def nearest_lane(self, xy, yaw: float | None = None, max_dist: float = _GRID_CELL_M / 2
                     ) -> tuple[str, float, float]:
        """``(lane_id, distance, tangent_yaw)`` of the nearest vehicle lane centre line.

        Among lanes that contain the point (distance <= half width), the one whose tangent is
        closest to ``yaw`` wins (junction internal lanes overlap). ``('', inf, nan)`` when no lane
        lies within ``max_dist`` (at most 10 m, the grid reach).
        """
        p = np.asarray(xy, dtype=np.float64).reshape(2)
        cand = self._grid.candidates(p)
        if len(cand) == 0:
            return "", float("inf"), float("nan")
        a, b = self._seg_a[cand], self._seg_b[cand]
        dist, _ = _project_on_segments(p, a, b)
        d = b - a
        tang = np.arctan2(d[:, 1], d[:, 0])
        owner = self._seg_owner[cand]
        inside = dist <= self._lane_width[owner] / 2.0
        if yaw is not None and inside.sum() > 1:
            diff = np.abs(np.angle(np.exp(1j * (tang - yaw))))
            score = np.where(inside, diff, np.inf)
            k = int(np.argmin(score))
        else:
            k = int(np.argmin(dist))
        if dist[k] > max_dist:
            return "", float("inf"), float("nan")
        return self._lane_order[owner[k]], float(dist[k]), float(tang[k])

    def lane_tangent(self, lane_id: str, xy) -> float:
        """Yaw of ``lane_id``'s centre line at the point nearest to ``xy``."""
        seg = self._lane_segs.get(lane_id)
        if seg is None:
            shape = self.lanes[lane_id].shape
            if len(shape) < 2:
                return float("nan")
            a, b = shape[:-1], shape[1:]
            keep = np.hypot(*(b - a).T) > 1e-6
            if not keep.any():
                return float("nan")
            a, b = a[keep], b[keep]
            seg = (a, b, np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0]))
            self._lane_segs[lane_id] = seg
        a, b, yaw = seg
        if len(a) == 1:
            return float(yaw[0])
        dist, _ = _project_on_segments(np.asarray(xy, dtype=np.float64).reshape(2), a, b)
        return float(yaw[int(np.argmin(dist))])

    def light_states(self, tls_states: dict[str, str]) -> np.ndarray:
        """int8 (M,) LIGHT_* colour of every light line from ``{tls_id: state string}``.

        A tls missing from ``tls_states`` (or a link index past its string) counts as green
        (i.e. unknown, not a hazard). A turn on red (``s``) is green here: it is a stop line
        (:meth:`light_stops`), not a light that holds the ego.
        """
        return _STATE_LUT[self.light_chars(tls_states)]

    def light_stops(self, tls_states: dict[str, str]) -> np.ndarray:
        """bool (M,): light lines whose link shows a turn on red now (``s``: stop, then go)."""
        return self.light_chars(tls_states) == ord(STOP_ON_RED_STATE)

    def light_chars(self, tls_states: dict[str, str]) -> np.ndarray:
        """uint8 (M,): the link-state character (ASCII code) of every light line now; ``G``
        where the tls or its link is missing."""
        if not self.tls_ids:
            return np.zeros(0, np.uint8)
        try:
            joined = "".join([tls_states[t] for t in self.tls_ids])
        except KeyError:
            joined = None
        if joined is not None and len(joined) == self._joined_len:
            codes = np.frombuffer(joined.encode("ascii", "replace"), np.uint8)
            return codes[self._joined_pos]
        # First call (learn the string lengths) or missing / resized programs: per tls.
        out = np.full(len(self.light_lines), ord("G"), np.uint8)
        lengths = {}
        for tls, (rows, links) in self._tls_rows.items():
            s = tls_states.get(tls)
            if not s:
                continue
            lengths[tls] = len(s)
            codes = np.frombuffer(s.encode("ascii", "replace"), np.uint8)
            ok = links < len(codes)
            out[rows[ok]] = codes[links[ok]]
        if len(lengths) == len(self.tls_ids):
            off, pos = 0, np.zeros(len(self.light_lines), np.int64)
            for t in self.tls_ids:
                rows, links = self._tls_rows[t]
                if (links >= lengths[t]).any():
                    break
                pos[rows] = off + links
                off += lengths[t]
            else:
                self._joined_len, self._joined_pos = off, pos
        return out


#: Bump when the drivable area, the pedestrian-exposed area or the grade crossings change.
GEOMETRY_VERSION = 1


def _geometry_cache_path(net_path: Path) -> Path:
    """Where the index's costly geometry of this network file is kept: the unions of the
    drivable and pedestrian-exposed areas and the grade crossings (most of the time of building
    an index of a city: 19 of 24 CPU-s on an 8,000-edge network), keyed by the file's hash."""
    h = hashlib.sha256()
    with open(net_path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return cache_dir() / "road_index" / f"{h.hexdigest()[:24]}-v{GEOMETRY_VERSION}.npz"


def _load_geometry(path: Path | None) -> dict | None:
    if path is None or not path.is_file():
        return None
    # shapely: loaded on first use, not when this module is imported
    import shapely

    try:
        with np.load(path, allow_pickle=False) as z:
            return {"drivable": shapely.from_wkb(z["drivable"].tobytes()),
                    "pedestrian_exposed": shapely.from_wkb(z["pedestrian_exposed"].tobytes()),
                    "grade_crossings": z["grade_crossings"].reshape(-1, 2)}
    except (OSError, ValueError, KeyError, shapely.errors.GEOSException):
        return None  # unreadable: rebuilt and rewritten


def _save_geometry(path: Path | None, geometry: dict) -> None:
    if path is None:
        return
    # shapely: loaded on first use, not when this module is imported
    import shapely

    arrays = {k: np.frombuffer(shapely.to_wkb(geometry[k]), np.uint8)
              for k in ("drivable", "pedestrian_exposed")}
    arrays["grade_crossings"] = np.asarray(geometry["grade_crossings"], np.float64)
    write_atomic(path, lambda f: np.savez(f, **arrays))


def light_states_from_tls(index: RoadIndex, tls_states: dict[str, str]) -> np.ndarray:
    """Module-level alias of :meth:`RoadIndex.light_states` (the world fills StopLines.state)."""
    return index.light_states(tls_states)
