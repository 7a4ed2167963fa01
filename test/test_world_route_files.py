"""A user's own SUMO demand file (``--routes-file``) instead of the generated background demand:
the world loads it at reset (the ego's mission route is still the world's), and every bad file is
one line naming the file and the value, before anything starts."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gp3_ros.core.errors import InputError

REPO = Path(__file__).resolve().parents[1]

GOOD = """<routes>
  <vType id="slowcar" maxSpeed="8" length="4.5"/>
  <route id="loop" edges="A0B0 B0C0 C0C1 C1C2"/>
  <vehicle id="user_v0" type="slowcar" route="loop" depart="0"/>
  <trip id="user_t0" depart="1" from="A2B2" to="C1C0"/>
  <flow id="user_f" begin="0" end="300" period="6" from="C2B2" to="A1A0"/>
  <person id="user_p0" depart="0">
    <walk from="A1B1" to="B1C1"/>
  </person>
</routes>
"""


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    from netgen import signalised_grid

    d = tmp_path_factory.mktemp("routes_file")
    net = signalised_grid(d)
    (d / "user.rou.xml").write_text(GOOD)
    return d, net


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.mark.slow
def test_the_world_drives_in_the_users_demand_only(grid, cache):
    from gp3_ros.world.sumo_session import EGO_ID
    from gp3_ros.world.world import DrivingWorld

    d, net = grid
    world = DrivingWorld(town=net, density="routes-file", seed=0, ego_driver="sumo",
                         route_files=[d / "user.rou.xml"])
    try:
        world.reset(seed=3)
        assert world.demand is None  # nothing generated
        ts = world.session.ts
        others = [v for v in ts.vehicle.getIDList() if v != EGO_ID]
        assert len(others) >= 3 and all(v.startswith("user_") for v in others), others
        assert "user_v0" in others and ts.vehicle.getTypeID("user_v0") == "slowcar"
        assert any(v.startswith("user_f.") for v in others)
        assert list(ts.person.getIDList()) == ["user_p0"]
        assert world.route.edges  # the mission route is the world's own
        for _ in range(50):
            r = world.step([0.0, 0.0])
        assert not r.terminated
    finally:
        world.close()


def test_a_redefined_default_type_does_not_become_the_ego(grid, cache, tmp_path):
    """SUMO's game scenarios redefine DEFAULT_VEHTYPE as a distribution (bicycles, buses): the
    ego is still a passenger car with the world's dimensions."""
    from gp3_ros.world.sumo_session import EGO_ID, EGO_TYPE
    from gp3_ros.world.world import DrivingWorld

    d, net = grid
    rou = tmp_path / "dist.rou.xml"
    rou.write_text(GOOD.replace('<vType id="slowcar" maxSpeed="8" length="4.5"/>',
                                '<vType id="slowcar" maxSpeed="8" length="4.5"/>\n'
                                '<vTypeDistribution id="DEFAULT_VEHTYPE"><vType id="bike" '
                                'vClass="bicycle" length="1.6" probability="1"/>'
                                '</vTypeDistribution>'))
    for driver in ("sumo", "policy"):
        world = DrivingWorld(town=net, density="routes-file", seed=0, ego_driver=driver,
                             route_files=[rou])
        try:
            world.reset(seed=5)
            vt = world.session.ts.vehicletype
            assert vt.getVehicleClass(EGO_TYPE) == "passenger"
            assert vt.getLength(EGO_TYPE) == pytest.approx(world.cfg.ego.length)
            assert world.session.ts.vehicle.getTypeID(EGO_ID) == EGO_TYPE
            assert vt.getVehicleClass(world.session.ts.vehicle.getTypeID("user_t0")) == "bicycle"
        finally:
            world.close()


def _bad_files(d: Path) -> dict:
    bad = {
        "missing": (None, "no such file"),
        "directory": (None, "is not a file"),
        "broken": ('<routes><vehicle id="x"', "not valid XML"),
        "root": ("<additional2/>", "root element <additional2>"),
        "empty": ('<routes><vType id="t"/></routes>', "holds no demand"),
        "edge": (GOOD.replace('to="C1C0"', 'to="C1XX"'),
                 "edge 'C1XX' (to of <trip id='user_t0'>) is not in the network grid.net.xml"),
        "route_edge": (GOOD.replace("C0C1 C1C2", "C0C1 nowhere"),
                       "edge 'nowhere' (edges of <route id='loop'>)"),
        "walk": (GOOD.replace('<walk from="A1B1"', '<walk from="Z9"'),
                 "edge 'Z9' (from of <walk> of <person id='user_p0'>)"),
        "route_ref": (GOOD.replace('route="loop"', 'route="lop"'), "route 'lop'"),
        "type_ref": (GOOD.replace('type="slowcar"', 'type="fastcar"'), "type 'fastcar'"),
        "ego": (GOOD.replace('id="user_v0"', 'id="ego"'), "id the world gives the ego"),
        "junction": ('<routes><trip id="j" depart="0" fromJunction="A0" toJunction="Q7"/>'
                     '</routes>', "junction 'Q7'"),
    }
    out = {}
    for name, (text, fragment) in bad.items():
        p = d / f"{name}.rou.xml"
        if name == "directory":
            p.mkdir(exist_ok=True)
        elif text is not None:
            p.write_text(text)
        out[name] = (p, fragment)
    return out


def test_bad_route_files_are_one_line_errors(grid, tmp_path):
    from gp3_ros.world.user_demand import check_route_files
    from gp3_ros.world.world import DrivingWorld

    d, net = grid
    for name, (path, fragment) in _bad_files(tmp_path).items():
        with pytest.raises(InputError) as e:
            check_route_files([d / "user.rou.xml", path], net)
        msg = str(e.value)
        assert "\n" not in msg and str(path) in msg and fragment in msg, (name, msg)
    with pytest.raises(InputError, match="C1XX"):  # the world checks too (library use)
        DrivingWorld(town=net, route_files=[_bad_files(tmp_path)["edge"][0]])
    assert check_route_files([d / "user.rou.xml"], net) == ((d / "user.rou.xml").resolve(),)


def test_route_files_hash_follows_the_content(tmp_path):
    from gp3_ros.world.user_demand import route_files_hash

    a, b = tmp_path / "a.rou.xml", tmp_path / "b.rou.xml"
    a.write_text(GOOD)
    b.write_text(GOOD)
    assert route_files_hash([a]) == route_files_hash([b])
    b.write_text(GOOD.replace('period="6"', 'period="7"'))
    assert route_files_hash([a]) != route_files_hash([b])
    assert route_files_hash([a, b]) != route_files_hash([b, a])


def _drive(*args, cache):
    env = dict(os.environ, GP3_CACHE=str(cache), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", "drive", *args],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=300)


@pytest.mark.slow
def test_drive_cli_with_a_routes_file(grid, cache, tmp_path):
    d, net = grid
    p = _drive("--net", str(net), "--routes-file", str(d / "user.rou.xml"), "--agent",
               "autopilot", "--routes", "2", "--json", cache=cache)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads(p.stdout)
    assert out["density"] == "routes-file" and len(out["routes"]) == 2
    assert out["route_files"] == [str((d / "user.rou.xml").resolve())]
    assert out["aggregate"]["route_completion"] > 0.0
    bad = _bad_files(tmp_path)["edge"][0]
    for args, fragment in (
            (["--routes-file", str(bad)], "'C1XX'"),
            (["--routes-file", str(d / "user.rou.xml"), "--density", "dense"],
             "--density 'dense' and --routes-file exclude each other")):
        p = _drive("--net", str(net), *args, "--json", cache=cache)
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert p.returncode == 2 and len(lines) == 1 and fragment in lines[0], p.stderr
        assert p.stdout == ""
