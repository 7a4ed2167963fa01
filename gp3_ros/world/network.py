"""A SUMO network file as the project sees it: the :class:`Town` record, the statistics streamed
from the ``.net.xml`` (:func:`net_stats`, no sumolib import) and the checks a user's network passes
before libsumo starts (:mod:`gp3_ros.world.net_checks`)."""

from __future__ import annotations

import dataclasses
import gzip
import hashlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from collections import Counter
from typing import Any

from gp3_ros.core.errors import InputError
from gp3_ros.world.net_checks import NetChecks

# Lanes faster than this hold proportionally fewer vehicles at the same time headway (density rule).
URBAN_SPEED = 13.89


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
    junction_types: dict[str, int] = field(default_factory=dict)  # SUMO junction type -> count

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


def allows(lane: ET.Element, vclass: str) -> bool:
    """Does a ``<lane>`` element allow ``vclass`` (its allow / disallow lists)?"""
    allow, disallow = lane.get("allow"), lane.get("disallow")
    if allow is not None:
        classes = allow.split()
        return vclass in classes or "all" in classes
    if disallow is not None:
        classes = disallow.split()
        return vclass not in classes and "all" not in classes
    return True


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


_allows, _sha256 = allows, sha256_file  # the names the modules used before the split


def open_net(path: Path):
    """A binary file object of a ``.net.xml`` or a gzip-compressed one (told by its magic
    bytes, as SUMO and sumolib do): many published networks ship as ``.net.xml.gz``."""
    with open(path, "rb") as f:
        magic = f.read(2)
    return gzip.open(path, "rb") if magic == b"\x1f\x8b" else open(path, "rb")



def junction_type_counts(net_path: Path) -> dict[str, int]:
    """SUMO junction type -> count of a network file (streamed; the towns cached before the
    count was part of the Town record)."""
    out: Counter = Counter()
    for _, el in ET.iterparse(open_net(Path(net_path))):
        if el.tag == "junction":
            out[el.get("type", "")] += 1
        el.clear()
    return dict(out)


def net_stats(net_path: Path, highway_min_speed: float = 21.9,
              check: bool = False) -> dict[str, Any]:
    """Counts and lengths of a ``.net.xml`` (or ``.net.xml.gz``), streamed with ElementTree (no
    sumolib import). ``check``: also check the connections, lanes and signal programs the way
    SUMO does when it loads the network (:class:`NetChecks`).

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
    checks = NetChecks() if check else None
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
                if checks is not None:
                    checks.junction(el)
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
                        if allows(lane, "passenger"):
                            drive.append((length, float(lane.get("speed", "0"))))
                        elif allows(lane, "pedestrian"):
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
        raise InputError(f"network {net_path}: the rules cannot drive it: no drivable lanes "
                         f"(no lane allows passenger cars)")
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
        "junction_types": dict(Counter(junction_types.values())),
    }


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
