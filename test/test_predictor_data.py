"""Window extraction for the predictor: ETH/UCY text files and gp3 collect logs; evaluation."""

from __future__ import annotations


import numpy as np
import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.core.state import PEDESTRIAN, VEHICLE
from gp3_ros.prediction import datasets as D


def write_eth(path, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(f"{f}\t{p}\t{x:.2f}\t{y:.2f}\n" for f, p, x, y in rows))


def straight(pid, f0, n, x0, y0, vx, vy, step=10):
    return [(f0 + k * step, float(pid), x0 + vx * 0.4 * k, y0 + vy * 0.4 * k) for k in range(n)]


def test_eth_ucy_windows_targets_and_neighbours(tmp_path):
    rows = (straight(1, 0, 20, 0, 0, 1, 0)            # full track: a target for 6 frames
            + straight(2, 50, 12, 0, 1, 1, 0)          # near agent 1, partial history at first
            + straight(3, 0, 20, 100, 100, 0, 1)       # far away: never a neighbour of 1
            + straight(4, 0, 10, 0, -1, 1, 0))         # too short to be a target (10 < 15)
    f = tmp_path / "eth" / "test" / "scene.txt"
    write_eth(f, rows)
    ws = D.load_eth_ucy(tmp_path, "eth", "test", 8, 7, 3.0, 8)
    targets = {(int(a), int(fr)) for a, fr in zip(ws.agent, ws.frame)}
    assert {a for a, _ in targets} == {1, 3}
    assert len([1 for a, _ in targets if a == 1]) == 20 - 15 + 1
    # the target's track is history then future, metres, 0.4 s apart
    w = np.flatnonzero(ws.agent == 1)[0]
    assert np.allclose(np.diff(ws.node_xy[w, :, 0]), 0.4, atol=0.01)
    # agent 3 (100 m away) is never a neighbour of agent 1; agent 2 is when present and close
    i1 = ws.agent == 1
    nb_max = ws.nb_valid[i1].any(-1).sum(-1)
    assert nb_max.max() >= 1
    for k in np.flatnonzero(i1):
        pts = ws.nb_xy[k][ws.nb_valid[k]]
        assert np.all(np.abs(pts - np.array([100, 100])).sum(-1) > 50)
    # Neighbours come nearest first (distance now), each with the contiguous recent part of its
    # history. Frame index 7 (raw frame 70) is agent 1's first target frame: agent 4 rides 1 m
    # beside it with its whole history, agent 2 (2.2 m away) appeared at index 5 (raw 50).
    (k,) = np.flatnonzero(i1 & (ws.frame == 7))
    valid = ws.nb_valid[k][ws.nb_valid[k].any(-1)]
    assert valid.tolist() == [[True] * 8, [False] * 5 + [True] * 3]
    assert np.allclose(ws.nb_xy[k, 0, -1], [2.8, -1.0], atol=0.01)  # agent 4 now
    assert np.allclose(ws.nb_xy[k, 1, -1], [0.8, 1.0], atol=0.01)  # agent 2 now
    # At index 10 agent 4 is gone (last seen at 9): only agent 2 is left, with 6 steps.
    (k,) = np.flatnonzero(i1 & (ws.frame == 10))
    valid = ws.nb_valid[k][ws.nb_valid[k].any(-1)]
    assert valid.tolist() == [[False] * 2 + [True] * 6]


def test_eth_ucy_bad_inputs(tmp_path):
    with pytest.raises(InputError, match="split"):
        D.eth_ucy_files(tmp_path, "nowhere", "test")
    with pytest.raises(InputError, match="no .txt"):
        D.eth_ucy_files(tmp_path, "eth", "test")
    bad = tmp_path / "eth" / "test" / "bad.txt"
    bad.parent.mkdir(parents=True)
    bad.write_text("1\t2\t3\n4\t5\t6\n")
    with pytest.raises(InputError, match="columns"):
        D.load_eth_ucy(tmp_path, "eth", "test", 8, 7, 3.0, 8)


def test_windows_save_load_roundtrip(tmp_path):
    g = D.grid_from_rows(np.repeat(np.arange(20), 2), np.tile([1, 2], 20),
                         np.stack([np.repeat(np.arange(20.0), 2), np.tile([0.0, 1.0], 20)], 1),
                         np.full(40, PEDESTRIAN, np.uint8))
    ws = D.extract_windows(g, 8, 7, 3.0, 4, PEDESTRIAN, [PEDESTRIAN], "s")
    assert len(ws) == 2 * (20 - 15 + 1)
    ws.save(tmp_path / "w.npz")
    back = D.WindowSet.load(tmp_path / "w.npz")
    assert np.array_equal(back.node_xy, ws.node_xy) and back.scene_names == ["s"]
    (tmp_path / "x.npz").write_bytes(b"nope")
    with pytest.raises(InputError):
        D.WindowSet.load(tmp_path / "x.npz")


def _episode(root, name, vehicles, peds, ego):
    from gp3_ros.world.trajectory_log import write_trajectory_dir

    def cols(rows):
        rows = np.asarray(rows, float).reshape(-1, 4)
        n = rows.shape[0]
        return {"frame": rows[:, 0].astype(np.int64), "agent_id": rows[:, 1].astype(np.int64),
                "x": rows[:, 2], "y": rows[:, 3], "yaw": np.zeros(n), "speed": np.zeros(n),
                "length": np.full(n, 4.5), "width": np.full(n, 1.9)}

    meta = {"town": "t", "density": "regular", "seed": 0, "dt": 0.4, "sensor_range": 50.0,
            "frames": 30, "format_version": 1}
    root.mkdir(parents=True, exist_ok=True)
    write_trajectory_dir(root / name, {"vehicles": cols(vehicles), "pedestrians": cols(peds),
                                       "ego": cols(ego)}, meta)


def test_collect_logs_windows(tmp_path):
    t = np.arange(30)
    veh = [(k, 5, 4.0 * k * 0.4 * 2.5, 0.0) for k in t]  # 10 m/s along x
    veh += [(k, 6, 4.0 * k, 3.5) for k in t[:10]]  # a short track: neighbour only
    peds = [(k, 5, 50.0, 0.5 * k) for k in t]  # same id as a vehicle: a different agent
    ego = [(k, 0, 4.0 * k - 20, 0.0) for k in t]
    _episode(tmp_path / "train", "ep0", veh, peds, ego)
    ws = D.load_collect(tmp_path, "train", "vehicle", 8, 7, 45.0, 8, ["vehicle"])
    assert set(ws.agent.tolist()) == {5, D.EGO_ID}  # the ego's track counts as a vehicle
    assert np.all(ws.node_class == VEHICLE)
    assert np.all(ws.nb_class[ws.nb_valid.any(-1)] == VEHICLE)
    pw = D.load_collect(tmp_path, "train", "pedestrian", 8, 7, 3.0, 8, ["pedestrian"])
    assert set(pw.agent.tolist()) == {5} and np.all(pw.node_class == PEDESTRIAN)
    no_ego = D.load_collect(tmp_path, "train", "vehicle", 8, 7, 45.0, 8, ["vehicle"],
                            include_ego=False)
    assert set(no_ego.agent.tolist()) == {5}
    with pytest.raises(InputError, match="no finished episodes"):
        D.load_collect(tmp_path, "test", "vehicle", 8, 7, 45.0, 8, ["vehicle"])


def test_collect_split_rules():
    from gp3_ros.cli.collect import split_of, unit_name

    assert split_of("town02", 0, ["town02"], [2]) == "test"
    assert split_of("town01", 2, ["town02"], [2]) == "val"
    assert split_of("town01", 0, ["town02"], [2]) == "train"
    assert unit_name("town01", "dense", 3) == "town01_dense_s3"


@pytest.mark.slow
def test_evaluation_report_structure_and_baselines():
    from gp3_ros.prediction.graph.evaluation import evaluate, mean_reports

    rng = np.random.default_rng(0)
    rows = []
    for a in range(6):
        v = rng.uniform(0.5, 1.5, 2)
        rows += [(k, a, float(v[0] * 0.4 * k + a), float(v[1] * 0.4 * k)) for k in range(25)]
    r = np.asarray(rows)
    g = D.grid_from_rows(r[:, 0], r[:, 1].astype(np.int64), r[:, 2:4],
                         np.full(len(r), PEDESTRIAN, np.uint8))
    ws = D.extract_windows(g, 8, 7, 3.0, 4, PEDESTRIAN, [PEDESTRIAN])
    rep = evaluate(None, ws)
    cv = rep["constant_velocity"]
    assert cv["ade"] < 1e-4 and cv["fde"] < 1e-4  # straight lines: CV is exact
    assert rep["constant_acceleration"]["ade"] < 1e-4
    for key in ("ade", "fde", "min_ade_20", "min_fde_20", "nll", "mse", "per_step"):
        assert key in cv
    assert len(cv["per_step"]["fde"]) == 7 and rep["n_windows"] == len(ws)
    m = mean_reports([rep, rep])
    assert m["constant_velocity"]["ade"] == pytest.approx(cv["ade"])


def test_collect_skips_finished_units_and_replaces_partial_ones(tmp_path, monkeypatch):
    """Resumability without running SUMO: finished units are skipped, the rest collected."""
    import argparse

    import gp3_ros.cli.collect as C
    import gp3_ros.world.towns as towns

    done = tmp_path / "train" / "town01_regular_s0.done"
    done.parent.mkdir(parents=True)
    done.write_text("{}")
    partial = tmp_path / "train" / "town01_regular_s1_ep000000_part000"
    partial.mkdir()
    calls = []

    def fake_unit(out, part, town, density, seed, steps, cfg, max_frames, upd=None):
        C._clear_partial(out / part, C.unit_name(town.name, density, seed))
        calls.append((part, town.name, density, seed))
        return {"unit": C.unit_name(town.name, density, seed), "part": part}

    class T:
        def __init__(self, name):
            self.name = name

    monkeypatch.setattr(C, "collect_unit", fake_unit)
    monkeypatch.setattr(towns, "get_town", lambda name: T(name))
    args = argparse.Namespace(out=tmp_path, towns=["town01", "town02"], densities=["regular"],
                              seeds=[0, 1, 2], steps=10, test_towns=["town02"], val_seeds=None,
                              config=None, max_frames=10, json=False, quiet=True)
    assert C.run(args) == 0
    assert ("train", "town01", "regular", 0) not in calls  # finished: skipped
    assert ("train", "town01", "regular", 1) in calls
    assert ("val", "town01", "regular", 2) in calls  # last seed = validation
    assert {c[0] for c in calls if c[1] == "town02"} == {"test"}
    assert not partial.exists()  # an unfinished unit is redone from scratch
