"""Link pairs SUMO's drivers do not protect (gp3_ros.rules.junction_conflicts.
unprotected_link_pairs): flagged where their paths cross or merge although the request matrix makes
them no foes, not for legitimate geometry; the city generator (test/junction_nets.py) removes its
own with netconvert prohibitions; ``gp3 towns --net`` reports them."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from gp3_ros.rules.junction_conflicts import UNPROTECTED_CLEARANCE_M, unprotected_link_pairs
from gp3_ros.world.link_protection import yielder
from junction_nets import junction_net, osm_like_city

# The priority junction of junction_net(): link 10 (WC->CE) and 1 (NC->CS) go straight across
# each other; 9 (WC->CS, a right turn) merges with 1 into lane CS_0. netconvert makes both pairs
# foes; _clear_foes() makes them no foes, as netconvert's conflict test wrongly did elsewhere.
CROSS = (1, 10)
MERGE = (1, 9)


def _clear_foes(net: Path, junction: str, pairs) -> Path:
    """A copy of ``net`` whose request matrix makes each link pair of ``junction`` no foes."""
    tree = ET.parse(net)
    j = next(e for e in tree.getroot().iter("junction") if e.get("id") == junction)
    rows = {int(r.get("index")): r for r in j.iter("request")}
    for a, b in pairs:
        for x, y in ((a, b), (b, a)):
            for attr in ("foes", "response"):
                bits = list(rows[x].get(attr))
                bits[len(bits) - 1 - y] = "0"
                rows[x].set(attr, "".join(bits))
    out = net.with_name("sabotaged.net.xml")
    tree.write(out)
    return out


@pytest.fixture(scope="module")
def priority_net(tmp_path_factory) -> Path:
    return junction_net(tmp_path_factory.mktemp("unprotected"), "priority")


def test_a_crossing_and_a_merge_without_foes_are_flagged(priority_net):
    assert unprotected_link_pairs(priority_net) == []  # netconvert protected every pair here
    pairs = unprotected_link_pairs(_clear_foes(priority_net, "C", [CROSS, MERGE]))
    got = {(p["link_a"], p["link_b"]): p for p in pairs}
    assert set(got) == {CROSS, MERGE}
    cross, merge = got[CROSS], got[MERGE]
    assert cross["crosses"] and cross["min_distance_m"] == 0.0
    assert (cross["from_edge_a"], cross["to_edge_a"], cross["from_edge_b"],
            cross["to_edge_b"]) == ("NC", "CS", "WC", "CE")
    assert cross["junction"] == "C" and cross["junction_type"] == "priority"
    assert cross["via_a"] == [":C_1_0"] and cross["dir_a"] == "s" and cross["state_a"] == "m"
    # a merge touches at the common lane's start: distance 0, not crossing
    assert not merge["crosses"] and merge["min_distance_m"] < 0.01
    assert merge["to_lane_a"] == merge["to_lane_b"] == "CS_0"


def test_only_pairs_closer_than_the_clearance_are_flagged(priority_net):
    # Links 0 (NC->CW, right) and 6 (SC->CE, right) turn in opposite corners, far apart: no
    # foes in the matrix and still not flagged.
    net = _clear_foes(priority_net, "C", [(0, 6), CROSS])
    flagged = {(p["link_a"], p["link_b"]) for p in unprotected_link_pairs(net)}
    assert flagged == {CROSS}
    with pytest.raises(ValueError, match="clearance_m = -1"):
        unprotected_link_pairs(net, clearance_m=-1)


def test_a_signal_that_never_releases_both_protects_them(tmp_path):
    net = junction_net(tmp_path, "traffic_light")  # the same layout, one signal program
    # 1 (NC->CS) and 10 (WC->CE) cross but have green in different phases; 5 (EC->CS, a left
    # turn) crosses the oncoming straight 10 while both have green
    pairs = unprotected_link_pairs(_clear_foes(net, "C", [CROSS, (5, 10)]))
    assert [(p["link_a"], p["link_b"], p["crosses"]) for p in pairs] == [(5, 10, True)]
    assert pairs[0]["junction_type"] == "traffic_light"


@pytest.fixture(scope="module")
def town03_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("gp3_cache")


def _town03(protect_links: bool):
    """town03 as shipped, or built without its link protection (what netconvert alone makes)."""
    import dataclasses

    from gp3_ros.world.town_config import load_towns_config
    from gp3_ros.world.towns import get_town

    cfg = load_towns_config()
    if not protect_links:
        cfg = dataclasses.replace(cfg, build=dataclasses.replace(cfg.build, protect_links=False))
    return get_town("town03", cfg)


def test_town03_is_built_with_its_links_protected(town03_cache, monkeypatch):
    monkeypatch.setenv("GP3_CACHE", str(town03_cache))
    town = _town03(protect_links=True)
    assert unprotected_link_pairs(town.net_path) == []
    con = ET.parse(town.net_path.with_name("town03.con.xml")).getroot()
    rules = {(p.get("prohibitor"), p.get("prohibited")) for p in con.iter("prohibition")}
    # junction 216: the left turn out of -570 into -217 goes first, the right turn 217 -> 570
    # that crossed it (SUMO's own driver collided there, issue 22) now yields
    assert ("-570->-217", "217->570") in rules
    assert len(rules) >= 10 and not list(con.iter("delete"))
    # and the towns that have no such pair are built as netconvert makes them: no file
    from gp3_ros.world.towns import get_town

    assert not get_town("town02").net_path.with_name("town02.con.xml").exists()


def test_town03_junction_216_is_flagged_and_its_dual_turn_lanes_are_not(town03_cache,
                                                                         monkeypatch):
    import shapely
    from gp3_ros.rules.junction_conflicts import JunctionConflicts
    from gp3_ros.rules.road_index import RoadIndex

    monkeypatch.setenv("GP3_CACHE", str(town03_cache))  # the town and the index's geometry
    index = RoadIndex.from_net(_town03(protect_links=False).net_path)  # netconvert's own
    pairs = unprotected_link_pairs(index)
    at_216 = [p for p in pairs if p["junction"] == "216"]
    # the right turn 217 -> 570 and the left turn out of 570 into 217 cross, no foes
    assert [(p["from_edge_a"], p["to_edge_a"], p["from_edge_b"], p["to_edge_b"], p["crosses"])
            for p in at_216] == [("217", "570", "-570", "-217", True)]
    assert all(p["min_distance_m"] < UNPROTECTED_CLEARANCE_M for p in pairs)
    # a car width is not enough: these left and right turns pass 1.87-1.88 m apart (two 1.8 m
    # cars' bodies meet on the curve), no foes either
    near = {(p["junction"], p["link_a"], p["link_b"]): p["min_distance_m"] for p in pairs}
    assert 1.8 < near[("199", 5, 6)] < 1.9 and 1.8 < near[("708", 0, 2)] < 1.9
    # Legitimate geometry: two links side by side (adjacent lanes into adjacent lanes of one
    # movement) lie about a lane width apart; none of them is flagged anywhere in the town.
    jc = JunctionConflicts.of(index)
    side_by_side = []
    for node in index.net.getNodes():
        links = sorted(jc._junction_links(node).items())
        for i, (va, (_, ca)) in enumerate(links):
            for vb, (_, cb) in links[i + 1:]:
                if (ca.getFrom(), ca.getTo()) == (cb.getFrom(), cb.getTo()) and \
                        ca.getFromLane() != cb.getFromLane() and \
                        ca.getToLane() != cb.getToLane():
                    side_by_side.append(shapely.distance(
                        shapely.linestrings(jc._polyline(jc._chain(va))),
                        shapely.linestrings(jc._polyline(jc._chain(vb)))))
    assert len(side_by_side) >= 10 and min(side_by_side) > UNPROTECTED_CLEARANCE_M
    # ... and stay unflagged where a wider clearance reaches across a lane width (side by side
    # by design, not a right-of-way question: no prohibition could express it)
    assert min(side_by_side) < 3.5
    wide = unprotected_link_pairs(index, clearance_m=3.5)
    assert len(wide) > len(pairs)
    assert not any((p["from_edge_a"], p["to_edge_a"]) == (p["from_edge_b"], p["to_edge_b"])
                   for p in wide)


def test_the_minor_link_else_the_left_turn_yields():
    def pair(state_a, dir_a, state_b, dir_b):
        return {"state_a": state_a, "dir_a": dir_a, "from_edge_a": "A", "to_edge_a": "B",
                "state_b": state_b, "dir_b": dir_b, "from_edge_b": "C", "to_edge_b": "D"}

    assert yielder(pair("M", "l", "m", "r"), {}) == "b"  # minor right turn before major left
    assert yielder(pair("m", "l", "m", "r"), {}) == "a"  # junction 54849's pair: left yields
    assert yielder(pair("=", "r", "=", "l"), {}) == "b"
    assert yielder(pair("o", "s", "o", "s"), {"A": 1, "C": 2}) == "a"  # the minor road's


def test_the_city_generator_leaves_no_unprotected_pair(tmp_path):
    raw = unprotected_link_pairs(osm_like_city(tmp_path / "raw", edges=320, seed=3,
                                               protect_links=False))
    assert len(raw) >= 5  # netconvert leaves some on this city
    history: list[int] = []
    fixed = osm_like_city(tmp_path / "fixed", edges=320, seed=3, history=history)
    assert unprotected_link_pairs(fixed) == []
    assert history[0] == len(raw) and history[-1] == 0
    con = (tmp_path / "fixed" / "city.con.xml").read_text()
    assert con.count("<prohibition ") >= len({(p["from_edge_a"], p["to_edge_a"],
                                              p["from_edge_b"], p["to_edge_b"]) for p in raw}) - 2
    # deterministic: the same seed writes the same prohibitions and the same network
    again = osm_like_city(tmp_path / "again", edges=320, seed=3)
    assert (tmp_path / "again" / "city.con.xml").read_text() == con
    assert _body(again) == _body(fixed)


def _body(net: Path) -> str:
    """The network without netconvert's header comment (it names the input paths)."""
    text = net.read_text()
    return text[text.index("<net "):]


def test_towns_cli_reports_unprotected_pairs(priority_net, tmp_path, monkeypatch, capsys):
    from gp3_ros.cli.main import build_parser

    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    net = _clear_foes(priority_net, "C", [CROSS])
    args = build_parser().parse_args(["towns", "--net", str(net), "--json"])
    assert args.func(args) == 0  # reported, not refused
    captured = capsys.readouterr()
    (row,) = json.loads(captured.out)["towns"]
    u = row["unprotected_link_pairs"]
    assert u["count"] == 1 and (u["pairs"][0]["link_a"], u["pairs"][0]["link_b"]) == CROSS
    assert "1 pair(s) at 1 junction(s)" in captured.err and "<prohibition" in captured.err
