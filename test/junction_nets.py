"""Small SUMO networks, one per junction type of SUMO's network format, made by netconvert from
plain XML (issue 22), and a large network shaped like an OpenStreetMap import for the scale
measurement (``python test/junction_nets.py city --edges 8000 --out DIR``).

Each junction network is one junction ``C`` with arms of ``ARM_M`` metres ending in dead ends (so
routes are planned on the whole graph and every route crosses the junction), except where the
type needs another shape: ``zipper`` (two lanes merging into one), ``dead_end`` (a road that ends),
``rail_signal`` (a rail line with a signal beside a road junction) and ``rail_crossing`` (a road
crossing a railway at ``C``).
"""

from __future__ import annotations

import argparse
import random
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ARM_M = 120.0
#: every junction type of SUMO's network format that a plain-XML node may carry ("internal" is
#: made by netconvert inside junctions with waiting points, "district" is a TAZ node).
NODE_TYPES = ("priority", "traffic_light", "traffic_light_unregulated",
              "traffic_light_right_on_red", "rail_crossing", "rail_signal", "allway_stop",
              "priority_stop", "right_before_left", "left_before_right", "unregulated", "zipper",
              "dead_end")


def _sumo_bin(tool: str) -> str:
    import sumo

    return str(Path(sumo.SUMO_HOME) / "bin" / tool)


def write_plain(prefix: Path, nodes: list[dict], edges: list[dict]) -> tuple[Path, Path]:
    paths = []
    for tag, items in (("node", nodes), ("edge", edges)):
        root = ET.Element(tag + "s")
        for it in items:
            ET.SubElement(root, tag, {k: str(v) for k, v in it.items()})
        path = prefix.with_name(prefix.name + f".{tag[:3]}.xml")
        ET.ElementTree(root).write(path)
        paths.append(path)
    return paths[0], paths[1]


def netconvert(prefix: Path, nodes: list[dict], edges: list[dict], *opts: str) -> Path:
    nod, edg = write_plain(prefix, nodes, edges)
    out = prefix.with_name(prefix.name + ".net.xml")
    subprocess.run([_sumo_bin("netconvert"), "-n", str(nod), "-e", str(edg), "-o", str(out),
                    "--no-warnings", "--no-turnarounds", *opts], check=True,
                   capture_output=True)
    return out


def _edge(eid: str, a: str, b: str, lanes: int = 1, speed: float = 13.89, **kw) -> dict:
    return {"id": eid, "from": a, "to": b, "numLanes": lanes, "speed": speed, **kw}


def _road(a: str, b: str, lanes: int = 1, priority: int = 1, **kw) -> list[dict]:
    return [_edge(f"{a}{b}", a, b, lanes, priority=priority, **kw),
            _edge(f"{b}{a}", b, a, lanes, priority=priority, **kw)]


def junction_net(directory: Path, kind: str) -> Path:
    """The small network for junction type ``kind`` (module doc)."""
    directory.mkdir(parents=True, exist_ok=True)
    prefix = directory / kind
    L = ARM_M
    if kind == "zipper":
        nodes = [{"id": "A", "x": -L, "y": 0}, {"id": "C", "x": 0, "y": 0, "type": "zipper"},
                 {"id": "B", "x": L, "y": 0}]
        edges = [_edge("AC", "A", "C", 2), _edge("CB", "C", "B", 1),
                 _edge("BC", "B", "C", 1), _edge("CA", "C", "A", 1)]
        return netconvert(prefix, nodes, edges)
    if kind == "dead_end":
        nodes = [{"id": "A", "x": -L, "y": 0}, {"id": "C", "x": 0, "y": 0},
                 {"id": "D", "x": L, "y": 0, "type": "dead_end"}]
        return netconvert(prefix, nodes, _road("A", "C") + _road("C", "D"))
    if kind == "rail_crossing":
        nodes = [{"id": "C", "x": 0, "y": 0, "type": "rail_crossing"},
                 {"id": "W", "x": -L, "y": 0}, {"id": "E", "x": L, "y": 0},
                 {"id": "N", "x": 0, "y": L}, {"id": "S", "x": 0, "y": -L}]
        edges = (_road("W", "C") + _road("C", "E")
                 + [_edge("NC", "N", "C", 1, 30.0, allow="rail"),
                    _edge("CS", "C", "S", 1, 30.0, allow="rail")])
        return netconvert(prefix, nodes, edges)
    if kind == "rail_signal":
        nodes = [{"id": "R0", "x": -L, "y": 40}, {"id": "C", "x": 0, "y": 40,
                                                  "type": "rail_signal"},
                 {"id": "R1", "x": L, "y": 40}, {"id": "W", "x": -L, "y": 0},
                 {"id": "M", "x": 0, "y": 0}, {"id": "E", "x": L, "y": 0},
                 {"id": "S", "x": 0, "y": -L}]
        edges = ([_edge("R0C", "R0", "C", 1, 30.0, allow="rail"),
                  _edge("CR1", "C", "R1", 1, 30.0, allow="rail")]
                 + _road("W", "M") + _road("M", "E") + _road("M", "S"))
        return netconvert(prefix, nodes, edges)
    nodes = [{"id": "C", "x": 0, "y": 0, "type": kind}, {"id": "W", "x": -L, "y": 0},
             {"id": "E", "x": L, "y": 0}, {"id": "N", "x": 0, "y": L},
             {"id": "S", "x": 0, "y": -L}]
    # West-east is the major road (priority 3), north-south the minor one.
    edges = _road("W", "C", priority=3) + _road("C", "E", priority=3) + _road("N", "C") + \
        _road("C", "S")
    return netconvert(prefix, nodes, edges, "--default.junctions.radius", "8")


def osm_like_city(directory: Path, edges: int = 8000, seed: int = 1, protect_links: bool = True,
                  history: list | None = None) -> Path:
    """A network shaped like an OpenStreetMap city import: a random planar street graph
    (netgenerate --rand) with one-way streets, 1-3 lanes, a seeded mix of junction types
    (signals, stops, right-before-left, ...) and level crossings (a short rail line through a
    road node of type rail_crossing), compiled by netconvert with sidewalks and crossings.
    ``edges``: about this many road edges. No ``unregulated`` or ``traffic_light_unregulated``
    junctions: netconvert's OpenStreetMap import makes neither, and at both SUMO's drivers do not
    yield inside the junction, so SUMO's own driver collides there by design (a route of the
    scale run ended so at an unregulated junction); junction_net() covers each type alone.

    ``protect_links``: rebuild with a ``<prohibition>`` per pair of links that netconvert left
    unprotected (no foes, yet their paths cross or pass within a car width: SUMO's own driver
    collided so at a junction of the scale run), until none is left (:func:`protect_links_build`);
    the prohibitions are kept in ``city.con.xml``. ``history``: if given, the count of such pairs
    of each build is appended to it."""
    directory.mkdir(parents=True, exist_ok=True)
    rng = random.Random(seed)
    gen = directory / "city_gen"
    iterations = max(10, int(edges / 2.9))  # netgenerate makes about 2.9 road edges per iteration
    subprocess.run([_sumo_bin("netgenerate"), "--rand", "--rand.iterations", str(iterations),
                    "--seed", str(seed), "--bidi-probability", "0.85", "--rand.min-distance",
                    "60", "--rand.max-distance", "160", "--default.speed", "13.89",
                    "--plain-output-prefix", str(gen), "-o", str(gen) + ".net.xml",
                    "--no-warnings", "--no-turnarounds"], check=True, capture_output=True)
    nodes = [dict(n.attrib) for n in ET.parse(str(gen) + ".nod.xml").getroot().iter("node")]
    edge_list = [{k: v for k, v in e.attrib.items()
                  if k in ("id", "from", "to", "numLanes", "speed", "priority", "shape")}
                 for e in ET.parse(str(gen) + ".edg.xml").getroot().iter("edge")]
    degree: dict[str, set] = {}
    for e in edge_list:
        degree.setdefault(e["from"], set()).add(e["to"])
        degree.setdefault(e["to"], set()).add(e["from"])
    mix = [("traffic_light", 0.15), ("priority_stop", 0.1), ("allway_stop", 0.05),
           ("right_before_left", 0.25), ("traffic_light_right_on_red", 0.03),
           ("zipper", 0.0)]  # the rest: priority (one draw per node: the mix stays seeded)
    by_id = {n["id"]: n for n in nodes}
    for n in nodes:
        n.pop("type", None)
        if len(degree.get(n["id"], ())) >= 3:
            u, acc = rng.random(), 0.0
            for kind, share in mix:
                acc += share
                if u < acc:
                    n["type"] = kind
                    break
            else:
                n["type"] = "priority"
    for e in edge_list:
        lanes = rng.choices((1, 2, 3), (0.7, 0.25, 0.05))[0]
        e["numLanes"] = str(lanes)
        e["speed"] = str(rng.choice((8.33, 13.89, 13.89, 16.67)))
        e["priority"] = str(lanes)
        e["disallow"] = "pedestrian"
    # Level crossings: a rail stub through a degree-2 road node (an OSM level crossing).
    two = sorted(n for n, nb in degree.items() if len(nb) == 2)
    rng.shuffle(two)
    for k, nid in enumerate(two[:max(1, len(nodes) // 200)]):
        n = by_id[nid]
        n["type"] = "rail_crossing"
        x, y = float(n["x"]), float(n["y"])
        a, b = f"rail{k}a", f"rail{k}b"
        nodes += [{"id": a, "x": f"{x - 30:.2f}", "y": f"{y + 30:.2f}"},
                  {"id": b, "x": f"{x + 30:.2f}", "y": f"{y - 30:.2f}"}]
        edge_list += [{"id": f"rail{k}in", "from": a, "to": nid, "numLanes": "1",
                       "speed": "30", "allow": "rail"},
                      {"id": f"rail{k}out", "from": nid, "to": b, "numLanes": "1",
                       "speed": "30", "allow": "rail"}]
    opts = ("--sidewalks.guess", "--sidewalks.guess.max-speed", "13.9", "--crossings.guess",
            "--walkingareas", "--junctions.corner-detail", "5", "--default.junctions.radius", "9",
            "--seed", str(seed))
    for p in directory.glob("city_gen*"):
        p.unlink()
    stale = directory / "city.con.xml"
    if stale.exists():
        stale.unlink()
    if not protect_links:
        return netconvert(directory / "city", nodes, edge_list, *opts)
    return protect_links_build(directory / "city", nodes, edge_list, opts, history)


def protect_links_build(prefix: Path, nodes: list[dict], edges: list[dict], opts=(),
                        history: list | None = None) -> Path:
    """netconvert ``nodes`` / ``edges`` through gp3_ros.world.link_protection.protect_links:
    rebuilt with a connection file of ``<prohibition>``s (``prefix``.con.xml) until no pair of
    links is left that SUMO's request matrix does not protect although their paths meet."""
    from gp3_ros.world.link_protection import protect_links

    def build(con: Path | None) -> Path:
        extra = ("--connection-files", str(con)) if con is not None else ()
        return netconvert(prefix, nodes, edges, *opts, *extra)

    priority = {e["id"]: int(e.get("priority", 0)) for e in edges}
    return protect_links(build, prefix.with_name(prefix.name + ".con.xml"), priority, history)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("city", help="the OpenStreetMap-shaped city network")
    c.add_argument("--edges", type=int, default=8000)
    c.add_argument("--seed", type=int, default=1)
    c.add_argument("--out", type=Path, required=True)
    c.add_argument("--no-protect-links", action="store_true",
                   help="keep the link pairs netconvert leaves unprotected (osm_like_city doc)")
    j = sub.add_parser("junctions", help="one small network per junction type")
    j.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    if args.what == "city":
        history: list[int] = []
        t0 = time.perf_counter()
        out = osm_like_city(args.out, args.edges, args.seed, not args.no_protect_links, history)
        print(f"unprotected link pairs per build: {' -> '.join(map(str, history)) or 'unchecked'}"
              f" ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
        print(out)
    else:
        for kind in NODE_TYPES:
            print(junction_net(args.out, kind))
    return 0


if __name__ == "__main__":
    sys.exit(main())
