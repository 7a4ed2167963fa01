"""Background traffic bounded around the ego's routes on a large network.

A city import of 8,000 edges holds about 3,700 vehicles and 5,500 people at ``regular`` density;
SUMO stepping all of them costs 160-200 ms per 0.1 s step, while the ego sees 60 m around it.
On a network with more than ``demand_region.min_edges`` vehicle edges (``config/towns.yaml``)
the world therefore hands SUMO only the part of the (whole, cached) demand that runs within
``ego_radius_m`` of the next ``route_horizon_m`` of the ego's route, current and next (the
*region*, moved on each time the ego enters a new edge of its plan):

- every agent's route is cut into its runs of consecutive edges inside the region; each run is
  one agent of its own, which appears at the run's first edge (the region's border, or its own
  start) and leaves at the run's last edge;
- a run departs when the agent would reach its first edge: its departure plus the free-flow time
  of the edges before it (vehicles x ``demand.vehicle_delay_factor``, people at
  ``demand.pedestrian_speed``); departures are handed to SUMO ``feed_s`` ahead, for the region of
  the moment, so a region left behind empties within a trip through it;
- edges that join the region (a new route) are populated at once from the demand's initial
  population (a snapshot of the steady state: the agents standing on those edges at t = 0,
  from where they stand), so the ego never drives into an empty region.

The runs are SUMO's own agents, inserted by SUMO with its safe-gap checks (``vehicle.add`` /
``person.add``), so nothing is placed into an occupied spot. Empty edges cost SUMO nothing per
step (measured: 0.01 ms a step on the empty 8,000-edge city), so the step time follows the
agents simulated. The demand files, their cache and every network at or below ``min_edges``
are unchanged: the region is a view of the demand, not another demand.
"""

from __future__ import annotations

import bisect
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np

from gp3_ros.core.files import write_atomic
from gp3_ros.core.paths import cache_dir
from gp3_ros.world.network import Town, allows, open_net
from gp3_ros.world.town_config import DemandRegionSection, load_towns_config


@dataclass
class _EdgeTable:
    """Normal edges of a network: ids, first-lane polylines (an STRtree) and free-flow data."""

    ids: list[str]
    pos: dict[str, int]
    tree: object  # shapely.STRtree over ``lines``
    lines: np.ndarray  # shapely LineStrings
    length: np.ndarray
    speed: np.ndarray
    nodes: list[tuple[str, str]]  # (from, to)
    n_vehicle_edges: int


@dataclass
class _Agent:
    person: bool
    id: str
    depart: float
    depart_pos: Optional[float]  # set for the initial population (a point along the route)
    edges: tuple[str, ...]
    attrs: dict[str, str]  # type, departLane, departSpeed (vehicles)
    offsets: np.ndarray  # seconds from departure to reaching each edge


_TABLES: dict[tuple[str, float], _EdgeTable] = {}
_AGENTS: dict[str, tuple[list[_Agent], list[_Agent], list[ET.Element]]] = {}


def edge_table(net: Path) -> _EdgeTable:
    """The normal edges of ``net`` (memoised per file and mtime)."""
    # shapely: loaded on first use, not when this module is imported
    import shapely
    from shapely.geometry import LineString

    key = (str(net), Path(net).stat().st_mtime)
    hit = _TABLES.get(key)
    if hit is not None:
        return hit
    ids, lines, length, speed, nodes, n_veh = [], [], [], [], [], 0
    for _, el in ET.iterparse(open_net(Path(net))):
        if el.tag == "edge":
            if el.get("function", "normal") == "normal":
                lanes = el.findall("lane")
                pts = [tuple(float(c) for c in p.split(",")[:2])
                       for p in (lanes[0].get("shape", "") if lanes else "").split()]
                if len(pts) >= 2:
                    ids.append(el.get("id", ""))
                    lines.append(LineString(pts))
                    length.append(float(lanes[0].get("length", "0")))
                    speed.append(max(float(ln.get("speed", "1")) for ln in lanes))
                    nodes.append((el.get("from", ""), el.get("to", "")))
                    n_veh += any(allows(ln, "passenger") for ln in lanes)
            el.clear()
    arr = np.array(lines, dtype=object)
    table = _EdgeTable(ids, {e: i for i, e in enumerate(ids)}, shapely.STRtree(arr), arr,
                       np.array(length), np.array(speed), nodes, n_veh)
    _TABLES[key] = table
    return table


def applies(town: Town, cfg: DemandRegionSection | None = None) -> bool:
    """Whether ``town``'s demand is bounded around the ego's routes (more vehicle edges than
    ``min_edges``)."""
    cfg = cfg or load_towns_config().demand_region
    n = town.n_edges if town.n_edges > 0 else edge_table(town.net_path).n_vehicle_edges
    return n > cfg.min_edges


def _load_agents(demand, table: _EdgeTable) -> tuple[list[_Agent], list[_Agent], list[ET.Element]]:
    """(initial population, flow sorted by departure, vTypes) of a demand's route files."""
    key = str(demand.vehicle_routes.parent)
    hit = _AGENTS.get(key)
    if hit is not None:
        return hit
    dcfg = load_towns_config().demand
    initial, flow, vtypes = [], [], []
    for path in demand.route_files():
        for el in ET.parse(path).getroot():
            if el.tag == "vType":
                vtypes.append(el)
                continue
            person = el.tag == "person"
            sub = el.find("walk" if person else "route")
            if sub is None or not sub.get("edges"):
                continue
            edges = tuple(e for e in sub.get("edges", "").split() if e in table.pos)
            if not edges:
                continue
            idx = np.fromiter((table.pos[e] for e in edges), np.int64, len(edges))
            if person:
                t = table.length[idx] / dcfg.pedestrian_speed
            else:
                t = dcfg.vehicle_delay_factor * table.length[idx] / np.maximum(
                    table.speed[idx], 0.1)
            offsets = np.concatenate(([0.0], np.cumsum(t)[:-1]))
            dp = el.get("departPos")
            attrs = {k: el.get(k) for k in ("type", "departLane", "departSpeed") if el.get(k)}
            a = _Agent(person, el.get("id", ""), float(el.get("depart", "0")),
                       float(dp) if dp is not None else None, edges, attrs, offsets)
            (initial if dp is not None else flow).append(a)
    flow.sort(key=lambda a: a.depart)
    _AGENTS[key] = (initial, flow, vtypes)
    return _AGENTS[key]


def _runs(edges: Sequence[str], inside: set[str]) -> list[tuple[int, int]]:
    """[start, end) index ranges of the maximal runs of ``edges`` inside ``inside``."""
    out, start = [], None
    for i, e in enumerate(edges):
        if e in inside:
            if start is None:
                start = i
        elif start is not None:
            out.append((start, i))
            start = None
    if start is not None:
        out.append((start, len(edges)))
    return out


class RegionFeeder:
    """Hands SUMO the agents of ``demand`` that run within ``ego_radius_m`` of the ego's routes
    (module docstring). ``cover`` sets the routes; ``step`` (called by the session before each
    simulation step) feeds departures ahead."""

    def __init__(self, demand, net_path: Path, cfg: DemandRegionSection | None = None) -> None:
        self.cfg = cfg or load_towns_config().demand_region
        self.table = edge_table(Path(net_path))
        self.initial, self.flow, self._vtypes = _load_agents(demand, self.table)
        self._departs = [a.depart for a in self.flow]
        self._max_offset = max((float(a.offsets[-1]) for a in self.flow), default=0.0)
        self.region: frozenset[str] = frozenset()
        self.fed_until = 0.0
        self._n = 0
        self.added_vehicles = 0
        self.added_persons = 0
        self._demand_dir = demand.vehicle_routes.parent

    # ------------------------------------------------------------------ setup
    def route_files(self) -> list[Path]:
        """The file SUMO starts with: the demand's vTypes only (the agents come from ``step``)."""
        path = cache_dir() / "demand_region" / f"{self._demand_dir.name}.vtypes.rou.xml"
        root = ET.Element("routes")
        root.extend(self._vtypes)
        text = ET.tostring(root, encoding="unicode") + "\n"
        if not path.is_file() or path.read_text() != text:
            write_atomic(path, text)
        return [path]

    def sumo_options(self) -> list[str]:
        """Options SUMO runs with on such a network (blocked insertions give up)."""
        return ["--max-depart-delay", f"{self.cfg.max_depart_delay_s:g}"]

    def region_of(self, routes: Iterable[Sequence[str]]) -> frozenset[str]:
        """Normal edges within ``ego_radius_m`` of the first ``route_horizon_m`` of ``routes``
        (each starts where the ego is; together they are the path ahead of it)."""
        t = self.table
        idx, left = set(), self.cfg.route_horizon_m
        for r in routes:
            for e in r:
                k = t.pos.get(e)
                if k is None:
                    continue
                if left <= 0.0:
                    break
                idx.add(k)
                left -= float(t.length[k])
        idx = sorted(idx)
        if not idx:
            return frozenset()
        hits = t.tree.query(t.lines[idx], predicate="dwithin", distance=self.cfg.ego_radius_m)
        return frozenset(t.ids[i] for i in np.unique(hits[1]))

    # ------------------------------------------------------------------ feeding
    def cover(self, ts, routes: Iterable[Sequence[str]], now: float) -> None:
        """Make the region the edges near ``routes``; edges new to it get the initial
        population standing on them and the departures already fed for the others."""
        new = self.region_of(routes)
        added = new - self.region
        self.region = new
        if not added:
            return
        for a in self.initial:
            if a.edges[0] in added:
                end = _runs(a.edges, new)[0][1]
                self._add(ts, a, 0, end, now, now, a.depart_pos)
        self._feed(ts, now, self.fed_until, now, added)

    def step(self, ts, now: float) -> None:
        """Before the step at ``now``: feed the next ``feed_s`` of departures when due."""
        if now + 1e-9 >= self.fed_until:
            hi = self.fed_until + self.cfg.feed_s
            self._feed(ts, self.fed_until, hi, now, None)
            self.fed_until = hi

    def _feed(self, ts, lo: float, hi: float, now: float, starts_in: Optional[set]) -> None:
        """Runs (in the region) whose own departure lies in [lo, hi); with ``starts_in`` only
        the runs starting on those edges."""
        if hi <= lo or not self.region:
            return
        region = self.region
        i0 = bisect.bisect_left(self._departs, lo - self._max_offset)
        i1 = bisect.bisect_left(self._departs, hi)
        for a in self.flow[i0:i1]:
            for s, e in _runs(a.edges, region):
                t = a.depart + float(a.offsets[s])
                if lo <= t < hi and (starts_in is None or a.edges[s] in starts_in):
                    self._add(ts, a, s, e, t, now, None)

    def _add(self, ts, a: _Agent, s: int, e: int, depart: float, now: float,
             depart_pos: Optional[float]) -> None:
        edges = list(a.edges[s:e])
        self._n += 1
        aid = f"{a.id}.{self._n}"
        when = max(depart, now)
        try:
            if a.person:
                t = self.table
                first = t.pos[edges[0]]
                if depart_pos is None:
                    depart_pos = self._end_towards(a.edges, s, s - 1)
                arrival = self._end_towards(a.edges, e - 1, e) if e < len(a.edges) \
                    else 0.5 * float(t.length[t.pos[edges[-1]]])
                ts.person.add(aid, edges[0], min(depart_pos, float(t.length[first]) - 0.1),
                              depart=when if when > now else -3.0,
                              typeID=a.attrs.get("type", "DEFAULT_PEDTYPE"))
                ts.person.appendWalkingStage(aid, edges, arrival)
                self.added_persons += 1
            else:
                rid = f"bd_route{self._n}"
                ts.route.add(rid, edges)
                ts.vehicle.add(aid, rid, typeID=a.attrs.get("type", "DEFAULT_VEHTYPE"),
                               depart="now" if when <= now else f"{when:.2f}",
                               departLane=a.attrs.get("departLane", "best"),
                               departPos=f"{depart_pos:.2f}" if depart_pos is not None
                               else "base",
                               departSpeed=a.attrs.get("departSpeed", "max"))
                self.added_vehicles += 1
        except ts.TraCIException:
            pass  # SUMO refuses this run (e.g. an edge its class may not use): as a route error

    def _end_towards(self, edges: Sequence[str], i: int, j: int) -> float:
        """Position on ``edges[i]`` at its end shared with ``edges[j]`` (a person enters or
        leaves a run there); the middle where they share no node."""
        t = self.table
        k = t.pos[edges[i]]
        length = float(t.length[k])
        if not 0 <= j < len(edges):
            return 0.5 * length
        a, b = t.nodes[k], t.nodes[t.pos[edges[j]]]
        if a[0] in b:
            return 0.1
        if a[1] in b:
            return max(length - 0.1, 0.1)
        return 0.5 * length


def region_feeder(town: Town, demand) -> Optional[RegionFeeder]:
    """A :class:`RegionFeeder` for ``demand`` where ``town`` is large enough to bound it, else
    None (the whole demand is loaded as generated)."""
    if demand is None or not applies(town):
        return None
    return RegionFeeder(demand, town.net_path)
