"""The town generator: a recipe of ``config/towns.yaml`` compiled into a SUMO network.

A recipe has an urban part (made by ``netgenerate``: grid, spider or random network, optionally with
roads removed and a seeded mix of junction types) and/or a highway part (plain ``.nod``/``.edg`` XML
written here: two carriageways on separate nodes, interchanges with on/off ramps, loops at the ends).
Both are written as plain XML and compiled by one ``netconvert`` call, so sidewalks, crossings,
walking areas, traffic lights and ramp acceleration lanes are all guessed by SUMO in one place.
The header comment netconvert writes (with a timestamp) is stripped, so a rebuild is byte-identical.
:func:`recipe_hash` names the build (recipe, build options, :data:`BUILD_VERSION`, SUMO version);
``gp3_ros.world.towns.get_town`` caches it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from gp3_ros.core.errors import ConfigError
from gp3_ros.world.link_protection import UnprotectedLinksLeft, protect_links
from gp3_ros.world.network import Town, net_stats, sha256_file
from gp3_ros.world.sumo_tools import run_tool, sumo_home, sumo_version
from gp3_ros.world.town_config import TownRecipe, TownsConfig, load_towns_config

# Bump when the build pipeline below changes the output for the same recipe.
BUILD_VERSION = 6  # 6: junction links protected (link_protection)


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
    run_tool(args, tmp, f"{what}: netgenerate", timeout_s, ConfigError)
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


def build_town(name: str, cfg: TownsConfig, out: Path) -> Town:
    """Build town ``name`` of ``cfg`` into the directory ``out``: the plain XML, one netconvert
    call, the header stripped, the Town record measured on the result."""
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

    def netconvert(con: Path | None) -> Path:
        extra = ["--connection-files", con.name] if con is not None else []
        run_tool(args + extra, out, f"{what}: netconvert", b.timeout_s, ConfigError)
        _strip_header(net)
        return net

    if b.protect_links:
        priority = {eid: int(e.get("priority", 0)) for eid, e in plain.edges.items()}
        try:
            protect_links(netconvert, out / f"{name}.con.xml", priority)
        except UnprotectedLinksLeft as e:
            raise ConfigError(f"{what}: {e}") from None
    else:
        netconvert(None)
    for tmp_file in out.iterdir():  # keep only the net and the plain inputs
        if tmp_file.name.startswith("urban"):
            tmp_file.unlink()
    stats = net_stats(net, b.highway_min_speed)
    town = Town(name=name, net_path=net, kind=recipe.kind, description=recipe.description,
                net_sha256=sha256_file(net), **stats)
    return town
