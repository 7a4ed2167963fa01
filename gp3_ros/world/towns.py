"""SUMO towns: reproducible networks built from the recipes in ``config/towns.yaml``.

A recipe has an urban part (made by ``netgenerate``: grid, spider or random network, optionally with
roads removed and a seeded mix of junction types) and/or a highway part (plain ``.nod``/``.edg`` XML
written here: two carriageways on separate nodes, interchanges with on/off ramps, loops at the ends).
Both are written as plain XML and compiled by one ``netconvert`` call, so sidewalks, crossings,
walking areas, traffic lights and ramp acceleration lanes are all guessed by SUMO in one place.

Built towns are cached under ``cache_dir()/towns/<name>-<hash>/`` where the hash covers the recipe,
the build options, this module's build version and the SUMO version; a build happens in a temporary
directory and is renamed into place under a file lock, so concurrent processes never see half a town.
The header comment netconvert writes (with a timestamp) is stripped, so a rebuild is byte-identical.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Optional

from gp3_ros.core.config import load_config, param, section
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.paths import cache_dir

# Bump when the build pipeline below changes the output for the same recipe.
BUILD_VERSION = 5

JUNCTION_TYPES = ("traffic_light", "allway_stop", "priority_stop", "priority",
                  "right_before_left")
KINDS = ("urban", "highway", "mixed")
STOP_TYPES = ("allway_stop", "priority_stop")
# Lanes faster than this hold proportionally fewer vehicles at the same time headway (density rule).
URBAN_SPEED = 13.89


# --------------------------------------------------------------------------------------------
# Configuration (config/towns.yaml)
# --------------------------------------------------------------------------------------------

@dataclass
class UrbanRecipe:
    """The netgenerate-made part of a town."""

    generator: str = param("grid", "netgenerate network type", choices=["grid", "spider", "rand"])
    options: list[str] = param([], "extra netgenerate options, one '--key=value' per item")
    speed: float = param(13.89, "speed limit of urban roads in m/s (<= 13.89 gets sidewalks)",
                         lo=2.0, hi=40.0)
    lanes: int = param(1, "lanes per direction (the maximum with --random-lanenumber)", lo=1, hi=6)
    offset: list[float] = param([0.0, 0.0], "translation (x, y) in m applied to the generated nodes")
    remove_roads: list[str] = param([], "roads to delete: 'A-B' removes both directions between "
                                        "nodes A and B (netgenerate node ids)")
    junction_mix: dict[str, float] = param(
        {}, "share of junctions with >= 3 arms per SUMO node type, drawn with the town seed; "
            "the rest are 'priority'; empty = netconvert's --tls.guess decides")
    tls_guess_threshold: float = param(
        40.0, "--tls.guess.threshold: minimum sum of incoming lane speeds (m/s) for a guessed light",
        lo=0.0, hi=1000.0)

    def validate(self) -> None:
        if len(self.offset) != 2:
            raise ConfigError(f"offset = {self.offset!r} must be [x, y]")
        for key, share in self.junction_mix.items():
            if key not in JUNCTION_TYPES:
                raise ConfigError(f"junction_mix.{key} is not a SUMO node type "
                                  f"(known: {', '.join(JUNCTION_TYPES)})")
            if not 0.0 <= float(share) <= 1.0:
                raise ConfigError(f"junction_mix.{key} = {share!r} is out of range [0, 1]")
        if sum(float(v) for v in self.junction_mix.values()) > 1.0 + 1e-9:
            raise ConfigError(f"junction_mix = {self.junction_mix!r} sums to more than 1")
        for road in self.remove_roads:
            if road.count("-") != 1:
                raise ConfigError(f"remove_roads item {road!r} must look like 'A-B'")
        for opt in self.options:
            if not opt.startswith("--"):
                raise ConfigError(f"options item {opt!r} must start with '--'")


@dataclass
class HighwayRecipe:
    """A straight two-carriageway highway with interchanges (plain XML written by this module)."""

    length_m: float = param(3000.0, "length of the highway in m", lo=300.0, hi=20000.0)
    lanes: int = param(3, "lanes per carriageway", lo=1, hi=6)
    speed: float = param(30.56, "highway speed limit in m/s (must exceed build.highway_min_speed)",
                         lo=15.0, hi=60.0)
    ramp_speed: float = param(16.67, "speed limit of ramps and interchange roads in m/s "
                                     "(> 13.89 so they get no sidewalks)", lo=5.0, hi=30.0)
    median_m: float = param(4.0, "gap between the two carriageways' inner edges in m", lo=0.0, hi=50.0)
    interchanges: list[float] = param([1000.0, 2000.0], "interchange centres, m from the west end")
    ramp_offset_m: float = param(160.0, "distance along the highway from an interchange centre to "
                                        "its diverge / merge point in m", lo=60.0, hi=1000.0)
    ramp_depth_m: float = param(70.0, "distance of the interchange roads from the carriageway in m",
                                lo=30.0, hi=500.0)
    end_loops: bool = param(True, "join the carriageways with a U-turn loop at both ends")
    connect_urban: list[int] = param([], "indices of interchanges whose south side is joined by "
                                         "roads to the nearest urban junctions (mixed towns)")

    def validate(self) -> None:
        for i, x in enumerate(self.interchanges):
            if not (self.ramp_offset_m + 100.0 <= x <= self.length_m - self.ramp_offset_m - 100.0):
                raise ConfigError(f"interchanges[{i}] = {x!r} must lie at least ramp_offset_m + 100 "
                                  f"from both ends of the {self.length_m} m highway")
        xs = sorted(self.interchanges)
        for a, b in zip(xs, xs[1:]):
            if b - a < 2 * self.ramp_offset_m + 200.0:
                raise ConfigError(f"interchanges = {self.interchanges!r} are closer than "
                                  f"2 * ramp_offset_m + 200 m")
        for i in self.connect_urban:
            if not 0 <= i < len(self.interchanges):
                raise ConfigError(f"connect_urban item {i!r} is not an interchange index")


@dataclass
class TownRecipe:
    kind: str = param("urban", "what the town is: urban, highway or mixed", choices=list(KINDS))
    description: str = param("", "one line shown by `gp3 towns`")
    seed: int = param(1, "seed for netgenerate / netconvert and the junction mix", lo=0, hi=2**31 - 1)
    urban: Optional[UrbanRecipe] = param(None, "the netgenerate part (urban and mixed towns)")
    highway: Optional[HighwayRecipe] = param(None, "the highway part (highway and mixed towns)")
    netconvert: list[str] = param([], "extra netconvert options for this town")

    def validate(self) -> None:
        if self.kind in ("urban", "mixed") and self.urban is None:
            raise ConfigError(f"kind = {self.kind!r} needs an 'urban' section")
        if self.kind in ("highway", "mixed") and self.highway is None:
            raise ConfigError(f"kind = {self.kind!r} needs a 'highway' section")
        if self.kind == "urban" and self.highway is not None:
            raise ConfigError("kind = 'urban' must not have a 'highway' section")
        if self.kind == "highway" and self.urban is not None:
            raise ConfigError("kind = 'highway' must not have an 'urban' section")
        if self.highway is not None and self.highway.connect_urban and self.urban is None:
            raise ConfigError("highway.connect_urban needs an 'urban' section")


@dataclass
class BuildSection:
    netconvert_common: list[str] = param(
        ["--no-turnarounds.except-deadend", "--junctions.corner-detail", "5",
         "--rectangular-lane-cut", "--default.lanewidth", "3.2"],
        "netconvert options for every town")
    netconvert_urban: list[str] = param(
        ["--sidewalks.guess", "--sidewalks.guess.max-speed", "13.9", "--crossings.guess",
         "--walkingareas"],
        "netconvert options added where a town has urban road (sidewalks, crossings, walking areas)")
    netconvert_highway: list[str] = param(
        ["--ramps.guess", "--ramps.ramp-length", "120"],
        "netconvert options added where a town has a highway (acceleration / deceleration lanes)")
    highway_min_speed: float = param(
        21.9, "edges at least this fast (m/s) count as highway when counting ramps", lo=5.0, hi=60.0)
    timeout_s: float = param(120.0, "time limit for one netgenerate / netconvert call in s",
                             lo=5.0, hi=3600.0)


@dataclass
class DensityLevel:
    vehicles: int = param(0, "vehicles present at once on the reference town", lo=0, hi=5000)
    pedestrians: int = param(0, "pedestrians present at once on the reference town", lo=0, hi=5000)


@dataclass
class DemandSection:
    """Background traffic (used by gp3_ros.world.demand)."""

    densities: dict[str, DensityLevel] = param(
        {"empty": DensityLevel(0, 0), "regular": DensityLevel(20, 50),
         "dense": DensityLevel(100, 250)},
        "NoCrash-style agents present at once on the reference town, per density name")
    reference_lane_km: float = param(
        4.496, "traffic lane length (km) of the reference town (our town01, Town01-size); vehicle "
               "counts scale by Town.traffic_lane_km / reference_lane_km", lo=0.1, hi=1000.0)
    reference_sidewalk_km: float = param(
        4.496, "sidewalk length (km) of the reference town; pedestrian counts scale by "
             "sidewalk_km / reference_sidewalk_km", lo=0.1, hi=1000.0)
    max_vehicles_per_lane_km: float = param(
        40.0, "cap on the vehicle target per traffic lane km (calibration backs off jams)",
        lo=1.0, hi=150.0)
    max_pedestrians_per_sidewalk_km: float = param(
        120.0, "cap on pedestrians per sidewalk km", lo=1.0, hi=1000.0)
    end_s: float = param(3600.0, "last departure time of the generated demand in s (episode horizon)",
                         lo=60.0, hi=86400.0)
    min_trip_m: float = param(250.0, "preferred minimum straight-line trip length in m "
                                     "(halved until trips can be drawn on small nets)",
                              lo=0.0, hi=10000.0)
    fringe_factor: float = param(1.0, "randomTrips --fringe-factor (weight of trips from the edge "
                                      "of the net)", lo=0.0, hi=1000.0)
    vehicle_class: str = param("passenger", "SUMO vClass of the background vehicles",
                               choices=["passenger", "taxi", "delivery", "private"])
    calibrate: bool = param(True, "simulate the demand (SUMO binary) to measure how many agents it "
                                  "keeps present and rescale the flow to the target")
    calibration_step_s: float = param(
        0.2, "calibration: SUMO step length in s (the world uses 0.1; 0.2 gives the same counts "
             "within a few % at half the cost, 1.0 overcounts dense highways by 25 %)",
        lo=0.05, hi=1.0)
    calibration_warmup_s: float = param(
        300.0, "calibration: the least simulated time skipped before averaging, in s",
        lo=0.0, hi=7200.0)
    warmup_trip_times: float = param(
        2.0, "calibration: mean trip times skipped before averaging (the flow's ramp-up)",
        lo=0.0, hi=20.0)
    calibration_window_s: float = param(900.0, "calibration: simulated time averaged over, in s",
                                        lo=60.0, hi=7200.0)
    vehicle_delay_factor: float = param(
        2.5, "initial guess: real trip time / free-flow trip time for vehicles", lo=1.0, hi=10.0)
    pedestrian_speed: float = param(1.2, "initial guess: mean walking speed in m/s", lo=0.3, hi=3.0)

    def validate(self) -> None:
        for name in ("empty", "regular", "dense"):
            if name not in self.densities:
                raise ConfigError(f"densities.{name} is missing")


@dataclass
class UserNetDemandSection:
    """Demand on a user's network (``--net``): any size, so generation is bounded. The shipped
    towns keep the fully calibrated demand of ``demand``."""

    flow_pool: int = param(300, "routed trips drawn once per agent type (besides the initial "
                                "population) and reused by the steady flow, so a calibration "
                                "round needs no new randomTrips / duarouter run", lo=10, hi=100000)
    calibration_agent_s: float = param(
        100000.0, "simulated agent-seconds of all calibration runs together (a person counts "
                  "0.3 of a vehicle; people get half, vehicles, calibrated alone, the rest): "
                  "each run is shortened to fit and measured over the later half of its span "
                  "when it cannot reach the steady state; 0 = no calibration",
        lo=0.0, hi=1e9)


@dataclass
class TownsConfig:
    build: BuildSection = section(BuildSection, "how recipes are compiled")
    demand: DemandSection = section(DemandSection, "background traffic densities")
    user_demand: UserNetDemandSection = section(UserNetDemandSection,
                                                "background traffic on user networks (--net)")
    towns: dict[str, TownRecipe] = param({}, "the town recipes, in listing order")

    def validate(self) -> None:
        if not self.towns:
            raise ConfigError("towns is empty")
        for name in self.towns:
            if not name.replace("_", "").isalnum():
                raise ConfigError(f"towns.{name}: a town name may only have letters, digits and _")


_CONFIG_CACHE: dict[str, TownsConfig] = {}


def load_towns_config(path: str | Path | None = None) -> TownsConfig:
    """The validated ``config/towns.yaml`` (or ``path``); the shipped one is read once."""
    key = str(path) if path is not None else ""
    if key not in _CONFIG_CACHE:
        _CONFIG_CACHE[key] = load_config(TownsConfig, path, "towns.yaml")
    return _CONFIG_CACHE[key]


def _town_names() -> list[str]:
    try:
        return list(load_towns_config().towns)
    except ConfigError:  # a broken shipped config must not break `import`
        return []


TOWN_NAMES: list[str] = _town_names()
DEFAULT_TOWN = "town01"


# --------------------------------------------------------------------------------------------
# The Town record and network statistics
# --------------------------------------------------------------------------------------------

@dataclass
class Town:
    """A built SUMO network and what it contains (figures measured on the net itself)."""

    name: str
    net_path: Path
    kind: str  # "urban" | "highway" | "mixed" | "custom"
    description: str
    area_km2: float  # bounding box of the net
    has_pedestrians: bool  # has sidewalks (lanes for pedestrians only)
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # xmin, ymin, xmax, ymax
    n_lights: int = 0  # traffic-light programs (tlLogic)
    n_stop_junctions: int = 0  # allway_stop + priority_stop junctions
    n_allway_stop: int = 0
    n_priority_stop: int = 0
    n_junctions: int = 0  # non-internal junctions that are not dead ends
    n_lanes: int = 0  # drivable (passenger) lanes on normal edges
    n_edges: int = 0  # drivable normal edges
    road_km: float = 0.0  # length of drivable normal edges
    lane_km: float = 0.0  # length of drivable lanes
    traffic_lane_km: float = 0.0  # lane length x min(1, URBAN_SPEED / lane speed): demand scaling
    sidewalk_km: float = 0.0  # length of pedestrian-only lanes
    n_crossings: int = 0
    n_walkingareas: int = 0
    n_on_ramps: int = 0  # merges of a slower edge into a highway edge
    n_off_ramps: int = 0  # diverges of a slower edge from a highway edge
    net_sha256: str = ""

    @property
    def size_m(self) -> tuple[float, float]:
        return (self.bounds[2] - self.bounds[0], self.bounds[3] - self.bounds[1])

    def to_json(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["net_path"] = str(self.net_path)
        d["bounds"] = list(self.bounds)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> "Town":
        d = dict(d)
        d["net_path"] = Path(d["net_path"])
        d["bounds"] = tuple(d["bounds"])
        return cls(**d)


def _allows(lane: ET.Element, vclass: str) -> bool:
    allow, disallow = lane.get("allow"), lane.get("disallow")
    if allow is not None:
        classes = allow.split()
        return vclass in classes or "all" in classes
    if disallow is not None:
        classes = disallow.split()
        return vclass not in classes and "all" not in classes
    return True


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def open_net(path: Path):
    """A binary file object of a ``.net.xml`` or a gzip-compressed one (told by its magic
    bytes, as SUMO and sumolib do): many published networks ship as ``.net.xml.gz``."""
    import gzip

    with open(path, "rb") as f:
        magic = f.read(2)
    return gzip.open(path, "rb") if magic == b"\x1f\x8b" else open(path, "rb")


class _NetChecks:
    """What can be checked in a network before libsumo starts: libsumo stops (or, for some
    broken connections, crashes the process) on what SUMO itself rejects, and a crash says
    nothing. Collected while :func:`net_stats` streams the file."""

    def __init__(self) -> None:
        self.lanes: dict[str, int] = {}  # edge -> number of lanes
        self.lane_ids: set[str] = set()
        self.internal: set[str] = set()  # internal edge ids
        self.conns: list[tuple[str, str, str, str, str, str, str]] = []
        self.tls: dict[str, int] = {}  # tlLogic id -> state length
        self.problems: list[str] = []

    def edge(self, el: ET.Element) -> None:
        eid = el.get("id", "")
        lanes = el.findall("lane")
        self.lanes[eid] = len(lanes)
        if el.get("function") == "internal":
            self.internal.add(eid)
        for ln in lanes:
            lid = ln.get("id", "")
            self.lane_ids.add(lid)
            pts = ln.get("shape", "").split()
            if len(pts) < 2:
                self.problems.append(f"lane {lid} has a broken shape ({len(pts)} point(s))")

    def connection(self, el: ET.Element) -> None:
        self.conns.append(tuple(el.get(k, "") for k in ("from", "to", "fromLane", "toLane",
                                                        "via", "tl", "linkIndex")))

    def tl_logic(self, el: ET.Element) -> None:
        states = [ph.get("state", "") for ph in el.findall("phase")]
        if states:
            self.tls[el.get("id", "")] = min(len(x) for x in states)

    def finish(self, net_path: Path) -> None:
        leaving: set[str] = set()
        for frm, to, fl, tl_, via, tls, link in self.conns:
            what = f"connection {frm} -> {to}"
            if frm not in self.lanes:
                self.problems.append(f"{what}: unknown from-edge {frm!r}")
                continue
            if to not in self.lanes:
                self.problems.append(f"{what}: unknown to-edge {to!r}")
                continue
            leaving.add(frm)
            for key, idx, edge in (("fromLane", fl, frm), ("toLane", tl_, to)):
                if not idx.lstrip("-").isdigit() or not 0 <= int(idx) < self.lanes[edge]:
                    self.problems.append(f"{what}: {key} {idx!r} but {edge} has "
                                         f"{self.lanes[edge]} lane(s)")
            if via and via not in self.lane_ids:
                self.problems.append(f"{what}: via-lane {via!r} does not exist")
            if tls:
                if tls not in self.tls:
                    self.problems.append(f"{what}: traffic light {tls!r} has no program")
                elif not link.isdigit() or int(link) >= self.tls[tls]:
                    self.problems.append(f"{what}: linkIndex {link!r} outside the "
                                         f"{self.tls[tls]} links of traffic light {tls!r}")
        for eid in sorted(self.internal - leaving):
            self.problems.append(f"internal edge {eid} leads nowhere (no connection from it)")
        if self.problems:
            more = f" (and {len(self.problems) - 1} more)" if len(self.problems) > 1 else ""
            raise InputError(f"network {net_path}: {self.problems[0]}{more}")


def net_stats(net_path: Path, highway_min_speed: float = 21.9,
              check: bool = False) -> dict[str, Any]:
    """Counts and lengths of a ``.net.xml`` (or ``.net.xml.gz``), streamed with ElementTree (no
    sumolib import). ``check``: also check the connections, lanes and signal programs the way
    SUMO does when it loads the network (:class:`_NetChecks`).

    Raises ``InputError`` (one line, naming the file) if it is not a readable SUMO network.
    """
    net_path = Path(net_path)
    if not net_path.is_file():
        raise InputError(f"network {net_path}: file does not exist")
    bounds = None
    root_tag = None
    n_tls = 0
    junction_types: dict[str, str] = {}
    edges: dict[str, dict[str, Any]] = {}
    n_cross = n_walk = 0
    lane_len = side_len = traffic_len = 0.0
    checks = _NetChecks() if check else None
    try:
        for event, el in ET.iterparse(open_net(net_path), events=("start", "end")):
            if event == "start":
                if root_tag is None:
                    root_tag = el.tag
                    if root_tag != "net":
                        raise InputError(f"network {net_path}: root element is <{root_tag}>, "
                                         f"not a SUMO <net>")
                continue
            tag = el.tag
            if tag == "location":
                b = el.get("convBoundary", "")
                try:
                    bounds = tuple(float(v) for v in b.split(","))
                except ValueError:
                    raise InputError(f"network {net_path}: malformed convBoundary {b!r}") from None
            elif tag == "tlLogic":
                n_tls += 1
                if checks is not None:
                    checks.tl_logic(el)
            elif tag == "junction":
                junction_types[el.get("id", "")] = el.get("type", "")
                el.clear()
            elif tag == "connection":
                if checks is not None:
                    checks.connection(el)
                el.clear()
            elif tag == "edge":
                if checks is not None:
                    checks.edge(el)
                func = el.get("function", "normal")
                if func == "crossing":
                    n_cross += 1
                elif func == "walkingarea":
                    n_walk += 1
                elif func == "normal":
                    drive = []
                    for lane in el.findall("lane"):
                        length = float(lane.get("length", "0"))
                        if _allows(lane, "passenger"):
                            drive.append((length, float(lane.get("speed", "0"))))
                        elif _allows(lane, "pedestrian"):
                            side_len += length
                    if drive:
                        lane_len += sum(l for l, _ in drive)
                        traffic_len += sum(l * min(1.0, URBAN_SPEED / max(v, 0.1))
                                           for l, v in drive)
                        edges[el.get("id", "")] = {
                            "from": el.get("from"), "to": el.get("to"), "lanes": len(drive),
                            "length": max(l for l, _ in drive),
                            "speed": max(s for _, s in drive)}
                el.clear()
    except ET.ParseError as e:
        raise InputError(f"network {net_path}: malformed XML ({e})") from None
    except (ValueError, TypeError) as e:
        raise InputError(f"network {net_path}: malformed value ({e})") from None
    except (OSError, EOFError) as e:  # e.g. a truncated .gz
        raise InputError(f"network {net_path}: unreadable ({e})") from None
    if root_tag is None:
        raise InputError(f"network {net_path}: empty file")
    if checks is not None:
        checks.finish(net_path)
    if not edges:
        raise InputError(f"network {net_path}: no drivable lanes (no lane allows passenger cars)")
    if bounds is None or len(bounds) != 4:
        raise InputError(f"network {net_path}: no <location convBoundary=...>")
    # Ramps: a junction where a slower drivable edge merges into / diverges from a highway edge.
    incoming: dict[str, list[dict]] = {}
    outgoing: dict[str, list[dict]] = {}
    for e in edges.values():
        incoming.setdefault(e["to"], []).append(e)
        outgoing.setdefault(e["from"], []).append(e)
    on_ramps = off_ramps = 0
    for node in set(incoming) | set(outgoing):
        ins, outs = incoming.get(node, []), outgoing.get(node, [])
        fast_in = [e for e in ins if e["speed"] >= highway_min_speed]
        slow_in = [e for e in ins if e["speed"] < highway_min_speed]
        fast_out = [e for e in outs if e["speed"] >= highway_min_speed]
        slow_out = [e for e in outs if e["speed"] < highway_min_speed]
        if fast_in and slow_in and len(fast_out) == 1 and not slow_out:
            on_ramps += 1
        if len(fast_in) == 1 and not slow_in and fast_out and slow_out:
            off_ramps += 1
    xmin, ymin, xmax, ymax = bounds
    types = [t for t in junction_types.values() if t not in ("internal", "dead_end")]
    return {
        "bounds": (xmin, ymin, xmax, ymax),
        "area_km2": round(max(xmax - xmin, 0.0) * max(ymax - ymin, 0.0) / 1e6, 4),
        "n_lights": n_tls,
        "n_allway_stop": types.count("allway_stop"),
        "n_priority_stop": types.count("priority_stop"),
        "n_stop_junctions": types.count("allway_stop") + types.count("priority_stop"),
        "n_junctions": len(types),
        "n_lanes": sum(e["lanes"] for e in edges.values()),
        "n_edges": len(edges),
        "road_km": round(sum(e["length"] for e in edges.values()) / 1000.0, 3),
        "lane_km": round(lane_len / 1000.0, 3),
        "traffic_lane_km": round(traffic_len / 1000.0, 3),
        "sidewalk_km": round(side_len / 1000.0, 3),
        "has_pedestrians": side_len > 0.0,
        "n_crossings": n_cross,
        "n_walkingareas": n_walk,
        "n_on_ramps": on_ramps,
        "n_off_ramps": off_ramps,
    }


def _probe_with_sumo(path: Path, sha: str) -> None:
    """Load the network once with the SUMO binary (a subprocess, so a crash cannot take this
    process with it) and turn its first error, or a crash, into one line. Cached per net hash."""
    ok = cache_dir() / "net_checks" / f"{sha[:24]}.ok"
    if ok.is_file():
        return
    args = [str(sumo_home() / "bin" / "sumo"), "-n", str(path), "--begin", "0", "--end", "1",
            "--no-step-log", "--no-warnings"]
    try:
        res = subprocess.run(args, env=_sumo_env(), capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        raise InputError(f"network {path}: SUMO did not load it within 300 s") from None
    if res.returncode != 0:
        lines = [l.strip() for l in (res.stderr + res.stdout).splitlines() if l.strip()]
        err = next((l for l in lines if l.startswith("Error")), lines[-1] if lines else "")
        how = (f"SUMO crashed loading it (signal {-res.returncode})" if res.returncode < 0
               else "SUMO rejects it")
        raise InputError(f"network {path}: {how}: {err or 'no message'}")
    ok.parent.mkdir(parents=True, exist_ok=True)
    ok.write_text(json.dumps({"net": str(path)}) + "\n")


def net_name(path: Path, sha: str) -> str:
    """Town name of a user network: its file stem and the start of its hash, so two different
    files that are both called ``osm.net.xml`` never report the same town."""
    name = path.name
    for suffix in (".net.xml.gz", ".net.xml", ".xml.gz", ".xml", ".gz"):
        if name.endswith(suffix):
            name = name[:-len(suffix)]
            break
    name = "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "net"
    return f"{name}-{sha[:8]}"


_NET_TOWNS: dict[tuple[str, float, int], Town] = {}


def town_from_net(path: str | Path) -> Town:
    """A user's ``.net.xml`` (or ``.net.xml.gz``) as a :class:`Town` (kind ``custom``, name =
    :func:`net_name`). Checked before anything starts libsumo: the XML, the connections, lanes
    and signal programs (:class:`_NetChecks`), then one load by the SUMO binary.

    Missing file, malformed XML, broken connections, a net SUMO rejects or a net without
    drivable lanes -> ``InputError`` naming the path and the first problem.
    """
    p = Path(path).expanduser()
    if p.is_dir():
        raise InputError(f"network {p}: is a directory, expected a .net.xml file")
    key = (str(p.resolve()), p.stat().st_mtime if p.is_file() else 0.0,
           p.stat().st_size if p.is_file() else 0)
    hit = _NET_TOWNS.get(key)
    if hit is not None:
        return hit
    stats = net_stats(p, load_towns_config().build.highway_min_speed, check=True)
    sha = _sha256(p)
    _probe_with_sumo(p.resolve(), sha)
    town = Town(name=net_name(p, sha), net_path=p.resolve(), kind="custom",
                description=f"user network {p.name}", net_sha256=sha, **stats)
    _NET_TOWNS[key] = town
    return town


# --------------------------------------------------------------------------------------------
# Building
# --------------------------------------------------------------------------------------------

def sumo_home() -> Path:
    import sumo

    return Path(sumo.SUMO_HOME)


def sumo_version() -> str:
    from importlib import metadata

    for dist in ("eclipse-sumo", "sumolib"):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return "unknown"


def _sumo_env() -> dict[str, str]:
    env = dict(os.environ)
    env["SUMO_HOME"] = str(sumo_home())
    return env


def _run_tool(args: list[str], cwd: Path, what: str, timeout_s: float) -> None:
    try:
        res = subprocess.run(args, cwd=cwd, env=_sumo_env(), capture_output=True, text=True,
                             timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise ConfigError(f"{what}: {Path(args[0]).name} ran longer than {timeout_s} s") from None
    if res.returncode != 0:
        lines = [l for l in (res.stderr + res.stdout).splitlines() if l.strip()]
        err = next((l for l in lines if l.startswith("Error")), lines[-1] if lines else "")
        raise ConfigError(f"{what}: {Path(args[0]).name} failed: {err.strip()}")


def recipe_hash(name: str, cfg: TownsConfig | None = None) -> str:
    cfg = cfg or load_towns_config()
    recipe = cfg.towns[name]
    payload = json.dumps({"recipe": dataclasses.asdict(recipe),
                          "build": dataclasses.asdict(cfg.build),
                          "build_version": BUILD_VERSION, "sumo": sumo_version()},
                         sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:12]


@dataclass
class _Plain:
    """Plain-XML network under construction: nodes {id: attrs}, edges {id: attrs}."""

    nodes: dict[str, dict[str, str]] = field(default_factory=dict)
    edges: dict[str, dict[str, str]] = field(default_factory=dict)

    def add_node(self, nid: str, x: float, y: float, type_: str | None = None) -> None:
        attrs = {"id": nid, "x": f"{x:.2f}", "y": f"{y:.2f}"}
        if type_:
            attrs["type"] = type_
        self.nodes[nid] = attrs

    def add_edge(self, eid: str, frm: str, to: str, lanes: int, speed: float, priority: int,
                 shape: list[tuple[float, float]] | None = None) -> None:
        attrs = {"id": eid, "from": frm, "to": to, "numLanes": str(lanes), "speed": f"{speed:.2f}",
                 "priority": str(priority), "disallow": "pedestrian"}
        if shape:
            attrs["shape"] = " ".join(f"{x:.2f},{y:.2f}" for x, y in shape)
        self.edges[eid] = attrs

    def add_road(self, a: str, b: str, lanes: int, speed: float, priority: int) -> None:
        self.add_edge(f"{a}_{b}", a, b, lanes, speed, priority)
        self.add_edge(f"{b}_{a}", b, a, lanes, speed, priority)

    def xy(self, nid: str) -> tuple[float, float]:
        n = self.nodes[nid]
        return float(n["x"]), float(n["y"])

    def write(self, prefix: Path) -> tuple[Path, Path]:
        nod, edg = prefix.with_suffix(".nod.xml"), prefix.with_suffix(".edg.xml")
        root = ET.Element("nodes")
        for nid in sorted(self.nodes):
            ET.SubElement(root, "node", self.nodes[nid])
        ET.ElementTree(root).write(nod, encoding="UTF-8", xml_declaration=True)
        root = ET.Element("edges")
        for eid in sorted(self.edges):
            ET.SubElement(root, "edge", self.edges[eid])
        ET.ElementTree(root).write(edg, encoding="UTF-8", xml_declaration=True)
        return nod, edg


def _stable_rank(seed: int, key: str) -> str:
    return hashlib.sha256(f"{seed}:{key}".encode()).hexdigest()


def _urban_part(recipe: TownRecipe, plain: _Plain, tmp: Path, timeout_s: float, what: str) -> None:
    u = recipe.urban
    assert u is not None
    gen = tmp / "urban"
    args = [str(sumo_home() / "bin" / "netgenerate"), f"--{u.generator}",
            "--seed", str(recipe.seed), "--default.speed", f"{u.speed}",
            "--default.lanenumber", str(u.lanes), "--plain-output-prefix", str(gen),
            "-o", str(gen) + ".net.xml", "--no-warnings"]
    for opt in u.options:
        args.extend(opt.split("=", 1))
    _run_tool(args, tmp, f"{what}: netgenerate", timeout_s)
    nodes = ET.parse(str(gen) + ".nod.xml").getroot()
    edges = ET.parse(str(gen) + ".edg.xml").getroot()
    dx, dy = u.offset
    for n in nodes.iter("node"):
        plain.add_node(n.get("id"), float(n.get("x")) + dx, float(n.get("y")) + dy)
    removed = set()
    for road in u.remove_roads:
        a, b = road.split("-")
        removed.add((a, b))
        removed.add((b, a))
    found = set()
    for e in edges.iter("edge"):
        key = (e.get("from"), e.get("to"))
        if key in removed:
            found.add(key)
            continue
        attrs = {k: v for k, v in e.attrib.items()
                 if k in ("id", "from", "to", "numLanes", "speed", "priority", "shape")}
        attrs["disallow"] = "pedestrian"  # walking only on the sidewalks netconvert adds
        if "shape" in attrs:
            pts = [tuple(float(c) for c in p.split(",")) for p in attrs["shape"].split()]
            attrs["shape"] = " ".join(f"{x + dx:.2f},{y + dy:.2f}" for x, y in pts)
        plain.edges[attrs["id"]] = attrs
    missing = sorted(f"{a}-{b}" for a, b in removed - found if (b, a) not in found)
    if missing:
        raise ConfigError(f"{what}: urban.remove_roads {missing[0]!r} is not a road of the "
                          f"generated network")
    # Drop nodes the removals left without edges.
    used = {e["from"] for e in plain.edges.values()} | {e["to"] for e in plain.edges.values()}
    for nid in [n for n in plain.nodes if n not in used]:
        del plain.nodes[nid]
    if u.junction_mix:
        neighbours: dict[str, set[str]] = {}
        for e in plain.edges.values():
            neighbours.setdefault(e["from"], set()).add(e["to"])
            neighbours.setdefault(e["to"], set()).add(e["from"])
        junctions = sorted((n for n, nb in neighbours.items() if len(nb) >= 3),
                           key=lambda n: _stable_rank(recipe.seed, n))
        start = 0
        for type_, share in u.junction_mix.items():
            count = int(round(share * len(junctions)))
            for nid in junctions[start:start + count]:
                plain.nodes[nid]["type"] = type_
            start += count
        for nid in junctions[start:]:
            plain.nodes[nid]["type"] = "priority"


def _highway_part(recipe: TownRecipe, plain: _Plain) -> None:
    """Two carriageways on separate nodes (needed for --ramps.guess), interchanges, end loops.

    Eastbound runs along y = 0 with its lanes to the south (SUMO spreads lanes to the right of the
    geometry), westbound along y = median with its lanes to the north. Each interchange has a
    service road on each side, fed by an off-ramp and feeding an on-ramp, and two overpasses
    (edges that cross the highway without a junction, i.e. grade-separated) joining the sides.
    """
    h = recipe.highway
    assert h is not None
    L, m, off, depth = h.length_m, h.median_m, h.ramp_offset_m, h.ramp_depth_m
    width = h.lanes * 3.2
    ys, yn = -depth - width, m + width + depth  # service roads, south and north
    e_x = sorted({0.0, L, *[x + s * off for x in h.interchanges for s in (-1, 1)]})
    for x in e_x:
        plain.add_node(f"hwE{x:.0f}", x, 0.0)
        plain.add_node(f"hwW{x:.0f}", x, m)
    for a, b in zip(e_x, e_x[1:]):
        plain.add_edge(f"hwE{a:.0f}_{b:.0f}", f"hwE{a:.0f}", f"hwE{b:.0f}", h.lanes, h.speed, 10)
        plain.add_edge(f"hwW{b:.0f}_{a:.0f}", f"hwW{b:.0f}", f"hwW{a:.0f}", h.lanes, h.speed, 10)
    for i, x in enumerate(h.interchanges):
        sa, sb, na, nb = f"ic{i}Sa", f"ic{i}Sb", f"ic{i}Na", f"ic{i}Nb"
        plain.add_node(sa, x - 60.0, ys)
        plain.add_node(sb, x + 60.0, ys)
        plain.add_node(na, x - 60.0, yn)
        plain.add_node(nb, x + 60.0, yn)
        rs = h.ramp_speed
        x0, x1 = x - off, x + off
        # Eastbound off-ramp leaves to the south, on-ramp rejoins from the south.
        plain.add_edge(f"ic{i}_offE", f"hwE{x0:.0f}", sa, 1, rs, 5,
                       [(x0, 0.0), (x0 + 40.0, -width - 1.0), (x - 60.0, ys)])
        plain.add_edge(f"ic{i}_onE", sb, f"hwE{x1:.0f}", 1, rs, 5,
                       [(x + 60.0, ys), (x1 - 40.0, -width - 1.0), (x1, 0.0)])
        # Westbound (travelling -x): off-ramp at x1 to the north, on-ramp at x0 from the north.
        plain.add_edge(f"ic{i}_offW", f"hwW{x1:.0f}", nb, 1, rs, 5,
                       [(x1, m), (x1 - 40.0, m + width + 1.0), (x + 60.0, yn)])
        plain.add_edge(f"ic{i}_onW", na, f"hwW{x0:.0f}", 1, rs, 5,
                       [(x - 60.0, yn), (x0 + 40.0, m + width + 1.0), (x0, m)])
        plain.add_road(sa, sb, 1, rs, 3)
        plain.add_road(na, nb, 1, rs, 3)
        plain.add_road(sa, na, 1, rs, 3)  # overpasses
        plain.add_road(sb, nb, 1, rs, 3)
    if h.end_loops:
        # A teardrop U-turn beyond each end (circle radius 30 m centred on the median line),
        # turning left, so the whole highway is one strongly connected loop.
        cy, rad = m / 2.0, 30.0
        for x, sgn, frm, to, a0 in ((L, 1.0, f"hwE{L:.0f}", f"hwW{L:.0f}", -150.0),
                                    (0.0, -1.0, "hwW0", "hwE0", 30.0)):
            cx = x + sgn * 70.0
            pts = [plain.xy(frm)]
            for k in range(13):
                a = math.radians(a0 + 300.0 * k / 12.0)
                pts.append((cx + rad * math.cos(a), cy + rad * math.sin(a)))
            pts.append(plain.xy(to))
            plain.add_edge(f"hwLoop{'E' if sgn > 0 else 'W'}", frm, to, min(2, h.lanes),
                           h.ramp_speed, 5, pts)


def _connect_urban(recipe: TownRecipe, plain: _Plain, urban_nodes: set[str]) -> None:
    h, u = recipe.highway, recipe.urban
    assert h is not None and u is not None
    for i in h.connect_urban:
        for side in ("Sa", "Sb"):
            nid = f"ic{i}{side}"
            x, y = plain.xy(nid)
            best = min(sorted(urban_nodes),
                       key=lambda n: (plain.xy(n)[0] - x) ** 2 + (plain.xy(n)[1] - y) ** 2)
            plain.add_road(nid, best, u.lanes, u.speed, 2)


def _strip_header(net: Path) -> None:
    """Drop netconvert's leading comment (it holds a timestamp and the absolute temp paths)."""
    text = net.read_text(encoding="utf-8")
    start = text.find("<!--")
    end = text.find("-->", start)
    if start != -1 and end != -1 and start < text.find("<net"):
        text = text[:start] + text[end + 3:].lstrip("\n")
    net.write_text(text, encoding="utf-8")


def _build(name: str, cfg: TownsConfig, out: Path) -> Town:
    recipe = cfg.towns[name]
    what = f"town {name}"
    b = cfg.build
    plain = _Plain()
    urban_nodes: set[str] = set()
    if recipe.urban is not None:
        _urban_part(recipe, plain, out, b.timeout_s, what)
        urban_nodes = set(plain.nodes)
    if recipe.highway is not None:
        if recipe.highway.speed < b.highway_min_speed:
            raise ConfigError(f"towns.{name}.highway.speed = {recipe.highway.speed!r} must be at "
                              f"least build.highway_min_speed = {b.highway_min_speed!r}")
        _highway_part(recipe, plain)
        if recipe.urban is not None and recipe.highway.connect_urban:
            _connect_urban(recipe, plain, urban_nodes)
    nod, edg = plain.write(out / name)
    net = out / f"{name}.net.xml"
    args = [str(sumo_home() / "bin" / "netconvert"), "-n", nod.name, "-e", edg.name,
            "-o", net.name, "--seed", str(recipe.seed), "--no-warnings",
            *b.netconvert_common]
    if recipe.urban is not None:
        args += b.netconvert_urban
        if not recipe.urban.junction_mix:
            args += ["--tls.guess", "--tls.guess.threshold", f"{recipe.urban.tls_guess_threshold}"]
    if recipe.highway is not None:
        args += b.netconvert_highway
    args += recipe.netconvert
    _run_tool(args, out, f"{what}: netconvert", b.timeout_s)
    _strip_header(net)
    for tmp_file in out.iterdir():  # keep only the net and the plain inputs
        if tmp_file.name.startswith("urban"):
            tmp_file.unlink()
    stats = net_stats(net, b.highway_min_speed)
    town = Town(name=name, net_path=net, kind=recipe.kind, description=recipe.description,
                net_sha256=_sha256(net), **stats)
    return town


@contextlib.contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """An exclusive advisory lock (fcntl) held for the ``with`` block, across processes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def town_dir(name: str, cfg: TownsConfig | None = None) -> Path:
    return cache_dir() / "towns" / f"{name}-{recipe_hash(name, cfg)}"


def _load_cached(final: Path) -> Town | None:
    meta = final / "town.json"
    if not meta.is_file():
        return None
    town = Town.from_json(json.loads(meta.read_text()))
    town.net_path = final / town.net_path.name  # the cache may have moved (GP3_CACHE)
    return town if town.net_path.is_file() else None


def cached_town(name: str, config: TownsConfig | None = None) -> Town | None:
    """The town if it is already built (never builds); unknown name -> ``InputError``."""
    cfg = config or load_towns_config()
    if name not in cfg.towns:
        raise InputError(f"unknown town {name!r} (known: {', '.join(cfg.towns)})")
    return _load_cached(town_dir(name, cfg))


_TOWN_CACHE: dict[tuple[str, str], Town] = {}


def get_town(name: str, config: TownsConfig | None = None) -> Town:
    """The town ``name`` from the recipes, built on first use and cached on disk."""
    cfg = config or load_towns_config()
    if name not in cfg.towns:
        raise InputError(f"unknown town {name!r} (known: {', '.join(cfg.towns)})")
    final = town_dir(name, cfg)
    key = (str(final), name)
    if key in _TOWN_CACHE and _TOWN_CACHE[key].net_path.is_file():
        return _TOWN_CACHE[key]
    town = _load_cached(final)
    if town is None:
        with file_lock(final.parent / f".{final.name}.lock"):
            town = _load_cached(final)  # another process may have built it meanwhile
            if town is None:
                tmp = Path(tempfile.mkdtemp(prefix=f".{name}-build-", dir=final.parent))
                try:
                    built = _build(name, cfg, tmp)
                    data = built.to_json()
                    data["net_path"] = str(final / built.net_path.name)
                    meta = tmp / "town.json"
                    meta.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
                    if final.exists():  # a stale, incomplete directory (no town.json)
                        shutil.rmtree(final)
                    os.replace(tmp, final)
                finally:
                    if tmp.exists():
                        shutil.rmtree(tmp, ignore_errors=True)
                town = _load_cached(final)
                assert town is not None
    _TOWN_CACHE[key] = town
    return town


def resolve_town(town: str | None, net: str | None) -> Town:
    """The town a CLI asked for: ``--net PATH`` (a user network) or ``--town NAME`` (a name
    that is the path of a network file counts as ``--net``)."""
    if town is not None and net is not None:
        raise InputError(f"--town {town!r} and --net {net!r} exclude each other; give one")
    if net is not None:
        return town_from_net(net)
    if town is not None and town not in TOWN_NAMES and (
            str(town).endswith((".xml", ".xml.gz")) or Path(town).is_file()):
        return town_from_net(town)  # a path where a town name was expected (vector env, ...)
    return get_town(town if town is not None else DEFAULT_TOWN)
