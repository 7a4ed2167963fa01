"""Junction links SUMO's request matrix leaves unprotected, fixed in netconvert.

netconvert sometimes makes two links of a junction no foes although their paths meet (typically a
right turn and the left turn out of the road it enters, at an acute junction): neither of SUMO's
drivers yields, nor does the ego's yield rule, which reads the same matrix, and SUMO's own driver
collides there (town03 junction 216; the generated city, issue 22). :func:`protect_links` rebuilds
a network with a connection file of ``<prohibition>``s, one per pair that
:func:`gp3_ros.rules.junction_conflicts.unprotected_link_pairs` finds, until none is left. The
towns (``town_builder``) and the test city (``test/junction_nets.py``) both build through it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

#: link direction -> how strongly it turns across traffic (the more, the more it yields)
_TURN_RANK = {"s": 0, "r": 1, "R": 2, "l": 3, "L": 4, "t": 5}
#: rebuilds before giving up: a prohibition makes a pair foes without moving any lane, so one
#: rebuild fixes almost every pair found; the pairs netconvert ignores a prohibition for take one
#: more (a lane link deleted) or two (the movement deleted)
MAX_PROTECT_ROUNDS = 4


class UnprotectedLinksLeft(RuntimeError):
    """Pairs were still unprotected after :data:`MAX_PROTECT_ROUNDS` rebuilds."""


def yielder(pair: dict, priority: dict[str, int]) -> str:
    """Which link of an unprotected pair ("a" or "b") is to yield: the minor one (its state is
    not major M/O), else the one turning more across traffic (a left turn before a right turn
    before straight on), else the one from the lower-priority road, else (deterministically) the
    one with the larger (from, to) edge ids."""
    def key(x: str):
        major = pair[f"state_{x}"] in ("M", "O")
        return (not major, _TURN_RANK.get(pair[f"dir_{x}"], 0),
                -priority.get(pair[f"from_edge_{x}"], 0),
                (pair[f"from_edge_{x}"], pair[f"to_edge_{x}"]))
    return "a" if key("a") > key("b") else "b"


def protect_links(build: Callable[[Path | None], Path], connection_file: Path,
                  priority: dict[str, int], history: list | None = None) -> Path:
    """Build with ``build(None)``, then rebuild with ``build(connection_file)`` until no pair of
    links is left that the request matrix does not protect although their paths meet.

    ``build(con)``: runs netconvert (``--connection-files con`` when ``con`` is not None) and
    returns the network's path. ``priority``: edge id -> road priority (picks the yielder among
    two minor links). Where netconvert ignores a prohibition (two links from one edge, or into
    adjacent lanes of one edge), the lane link that turns more is deleted, then, where netconvert
    put it back, the movement. A network with no such pair is built once and no connection file
    is written, so its output is what netconvert alone makes. Deterministic: the entries are
    sorted and each pair's yielder is a function of the pair (:func:`yielder`). ``history``: the
    count of pairs of each build is appended to it."""
    from gp3_ros.rules.junction_conflicts import unprotected_link_pairs  # shapely, on use

    prohibitions: set[tuple[str, str]] = set()  # (prohibitor, prohibited) "from->to" edges
    deletions: set[tuple[str, ...]] = set()  # (from, to[, fromLane, toLane])
    tried_del: set[tuple[str, ...]] = set()
    out = build(None)
    for rebuilds in range(MAX_PROTECT_ROUNDS + 1):
        pairs = unprotected_link_pairs(out)
        if history is not None:
            history.append(len(pairs))
        if not pairs:
            return out
        if rebuilds == MAX_PROTECT_ROUNDS:
            break
        tried = set(prohibitions)  # those of earlier builds
        for p in pairs:
            y = yielder(p, priority)
            o = "b" if y == "a" else "a"
            rule = (f"{p[f'from_edge_{o}']}->{p[f'to_edge_{o}']}",
                    f"{p[f'from_edge_{y}']}->{p[f'to_edge_{y}']}")
            if rule not in tried:
                prohibitions.add(rule)
                continue
            x = max("ab", key=lambda x: (_TURN_RANK.get(p[f"dir_{x}"], 0), x == y))
            lane_link = (p[f"from_edge_{x}"], p[f"to_edge_{x}"],
                         p[f"from_lane_{x}"].rsplit("_", 1)[1],
                         p[f"to_lane_{x}"].rsplit("_", 1)[1])
            deletions.add(lane_link if lane_link not in tried_del else lane_link[:2])
        tried_del |= deletions
        root = ET.Element("connections")
        for prohibitor, prohibited in sorted(prohibitions):
            ET.SubElement(root, "prohibition", {"prohibitor": prohibitor,
                                                "prohibited": prohibited})
        for d in sorted(deletions):
            ET.SubElement(root, "delete", dict(zip(("from", "to", "fromLane", "toLane"), d)))
        ET.indent(root)
        ET.ElementTree(root).write(connection_file)
        out = build(connection_file)
    raise UnprotectedLinksLeft(
        f"{out}: {len(pairs)} unprotected link pair(s) left after {MAX_PROTECT_ROUNDS} rebuilds "
        f"with prohibitions (first: junction {pairs[0]['junction']}, "
        f"{pairs[0]['from_edge_a']}->{pairs[0]['to_edge_a']} / "
        f"{pairs[0]['from_edge_b']}->{pairs[0]['to_edge_b']})")
