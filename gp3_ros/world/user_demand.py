"""A user's own SUMO demand files (``.rou.xml``) instead of the generated background demand.

``DrivingWorld(..., route_files=[...])`` loads these files into SUMO at every reset instead of
calling :func:`gp3_ros.world.demand.make_demand`; the ego's mission route still comes from the
world. The world runs SUMO with ``--ignore-route-errors`` (a generated trip that cannot be routed
must not stop an episode), so SUMO would silently drop a vehicle on an edge the network does not
have: :func:`check_route_files` checks the files before anything starts, and every problem is one
``InputError`` line naming the file and the value:

- the file is missing, a directory, not XML, or its root is not ``<routes>`` / ``<additional>``;
- it holds no demand (no ``vehicle``, ``trip``, ``flow``, ``person``, ``personFlow``,
  ``container`` or ``containerFlow``);
- an edge (``edges``, ``from``, ``to``, ``via``, ``edge`` attributes; the edge of a ``lane``) or a
  junction (``fromJunction``, ``toJunction``) that is not in the network;
- a ``route`` or ``type`` reference that no file defines (SUMO's ``DEFAULT_*`` types excepted);
- an id the world uses itself (the ego vehicle ``ego``, its vType ``gp3_ego``).

:func:`route_files_hash` is the content hash the evaluation runner puts in its configuration hash,
so a changed file re-drives the routes driven with it.
"""

from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Sequence

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_atomic
from gp3_ros.core.paths import cache_dir
from gp3_ros.world.network import open_net

#: the density label of routes driven with user demand files (results, tables)
USER_DEMAND_LABEL = "routes-file"
#: the vType the ego is copied from with user demand: SUMO's passenger defaults. A user file may
#: redefine ``DEFAULT_VEHTYPE`` (SUMO's game scenarios make it a distribution with bicycles,
#: buses and trucks), and a copy of that would give the ego a sampled member's class and
#: parameters ("Invalid departLane" for a bicycle ego on a car lane: measured on fkk_in).
EGO_BASE_TYPE = "gp3_ego_base"
#: bump when what the world does with user demand files changes (part of the evaluation's
#: configuration hash of routes driven with them)
USER_DEMAND_VERSION = 2
#: elements that put traffic into the simulation
DEMAND_TAGS = ("vehicle", "trip", "flow", "person", "personFlow", "container", "containerFlow")
#: attributes holding one or more (space-separated) edge ids
EDGE_ATTRS = ("edges", "from", "to", "via", "edge")
JUNCTION_ATTRS = ("fromJunction", "toJunction")
#: vehicle / person types SUMO always knows
SUMO_DEFAULT_TYPES = ("DEFAULT_VEHTYPE", "DEFAULT_PEDTYPE", "DEFAULT_BIKETYPE",
                      "DEFAULT_CONTAINERTYPE", "DEFAULT_TAXITYPE", "DEFAULT_RAILTYPE")


@lru_cache(maxsize=16)
def _net_ids(net_path: str, mtime: float) -> tuple[frozenset, frozenset]:
    """(ids of the normal edges (no internal, crossing or walking-area ones), junction ids) of a network (plain or gzip)."""
    edges, junctions = set(), set()
    with open_net(Path(net_path)) as f:
        for _, el in ET.iterparse(f, events=("end",)):
            if el.tag == "edge" and el.get("function") in (None, "normal") and el.get("id"):
                edges.add(el.get("id"))
            elif el.tag == "junction" and el.get("type") != "internal" and el.get("id"):
                junctions.add(el.get("id"))
            if el.tag in ("edge", "junction", "connection", "tlLogic", "roundabout"):
                el.clear()
    return frozenset(edges), frozenset(junctions)


def net_ids(net_path: str | Path) -> tuple[frozenset, frozenset]:
    p = Path(net_path).resolve()
    return _net_ids(str(p), p.stat().st_mtime)


def _parse(path: Path, flag: str) -> ET.Element:
    if not path.exists():
        raise InputError(f"{flag} {path}: no such file")
    if not path.is_file():
        raise InputError(f"{flag} {path}: is not a file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise InputError(f"{flag} {path}: not valid XML ({e})") from None
    except OSError as e:
        raise InputError(f"{flag} {path}: cannot be read ({e.strerror})") from None
    if root.tag not in ("routes", "additional"):
        raise InputError(f"{flag} {path}: root element <{root.tag}>, expected <routes> "
                         f"(a SUMO route file)")
    return root


def _what(el: ET.Element, parent: ET.Element | None) -> str:
    me = f"<{el.tag}" + (f" id={el.get('id')!r}" if el.get("id") else "") + ">"
    if parent is not None and parent.get("id"):
        me += f" of <{parent.tag} id={parent.get('id')!r}>"
    return me


def check_route_files(paths: Sequence[str | Path], net_path: str | Path,
                      flag: str = "--routes-file") -> tuple[Path, ...]:
    """The resolved paths of ``paths`` once every check of the module docstring passed against
    the network ``net_path``; ``InputError`` naming ``flag``, the file and the value otherwise."""
    # numpy (via gp3_ros.world): loaded on first use, not at import
    from gp3_ros.world.sumo_session import EGO_ID, EGO_TYPE

    files = [Path(p).expanduser() for p in paths]
    if not files:
        raise InputError(f"{flag}: no file given")
    edges, junctions = net_ids(net_path)
    net_name = Path(net_path).name
    roots = [(f, _parse(f, flag)) for f in files]
    routes_defined, types_defined = set(), set(SUMO_DEFAULT_TYPES)
    for _, root in roots:
        for el in root.iter():
            if el.tag == "route" and el.get("id"):
                routes_defined.add(el.get("id"))
            elif el.tag in ("routeDistribution", "vTypeDistribution") and el.get("id"):
                (routes_defined if el.tag == "routeDistribution" else types_defined).add(
                    el.get("id"))
            elif el.tag == "vType" and el.get("id"):
                types_defined.add(el.get("id"))
    for f, root in roots:
        n_demand = 0
        stack: list[tuple[ET.Element, ET.Element | None]] = [(c, None) for c in root]
        while stack:
            el, parent = stack.pop()
            stack.extend((c, el) for c in el)
            if el.tag in DEMAND_TAGS:
                n_demand += 1
                if el.get("id") == EGO_ID:
                    raise InputError(f"{flag} {f}: {_what(el, None)} uses the id the world "
                                     f"gives the ego; rename it")
                rid = el.get("route")
                if rid and rid not in routes_defined:
                    raise InputError(f"{flag} {f}: route {rid!r} of {_what(el, None)} is not "
                                     f"defined in the route files")
                tid = el.get("type")
                if tid and tid not in types_defined:
                    raise InputError(f"{flag} {f}: type {tid!r} of {_what(el, None)} is not "
                                     f"defined in the route files")
            if el.tag in ("vType", "vTypeDistribution") and el.get("id") in (EGO_TYPE,
                                                                             EGO_BASE_TYPE):
                raise InputError(f"{flag} {f}: <{el.tag} id={el.get('id')!r}> uses the id of "
                                 f"a type the world defines for the ego; rename it")
            for attr in EDGE_ATTRS:
                for e in (el.get(attr) or "").split():
                    if e not in edges:
                        raise InputError(f"{flag} {f}: edge {e!r} ({attr} of "
                                         f"{_what(el, parent)}) is not in the network {net_name}")
            lane = el.get("lane")
            if lane and el.tag in ("stop", "vehicle", "trip", "flow"):
                e = lane.rsplit("_", 1)[0]
                if e not in edges:
                    raise InputError(f"{flag} {f}: lane {lane!r} ({_what(el, parent)}) is not "
                                     f"in the network {net_name}")
            for attr in JUNCTION_ATTRS:
                j = el.get(attr)
                if j and j not in junctions:
                    raise InputError(f"{flag} {f}: junction {j!r} ({attr} of "
                                     f"{_what(el, parent)}) is not in the network {net_name}")
        if n_demand == 0:
            raise InputError(f"{flag} {f}: holds no demand (no {', '.join(DEMAND_TAGS)} "
                             f"element)")
    return tuple(f.resolve() for f in files)


def route_files_hash(paths: Iterable[str | Path]) -> str:
    """Content hash of the files in order (the file names do not matter)."""
    h = hashlib.sha256()
    for p in paths:
        data = Path(p).read_bytes()
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()[:16]


def ego_base_type_file() -> Path:
    """A route file defining :data:`EGO_BASE_TYPE` (vClass passenger, every other parameter
    SUMO's default), written once into the cache."""
    path = cache_dir() / "user_demand" / f"{EGO_BASE_TYPE}.rou.xml"
    text = f'<routes>\n    <vType id="{EGO_BASE_TYPE}" vClass="passenger"/>\n</routes>\n'
    if not path.is_file() or path.read_text() != text:
        write_atomic(path, text)
    return path
