"""Training / evaluation windows for the trajectory predictor, from ETH/UCY and from ``gp3 collect``.

A *window* is one target agent at one frame ``t``: its full track over ``history`` past steps
(ending at ``t``) and ``horizon`` future steps, plus the histories of its neighbours, i.e. every
other agent present at ``t`` (of the model's neighbour classes) that comes within the edge radius
at some history step. Neighbour histories may be partial (an agent seen for two steps): exactly
what :class:`~gp3_ros.prediction.history.TrackHistory` gives at run time, so training and inference
see the same inputs. Only targets (full history and full future) count in the loss and metrics.

Everything is numpy (no torch here): the scene is put on a dense (frame, agent) grid once and the
windows of one frame are extracted for all targets at once.

Sources:
- ETH/UCY (``<root>/<split>/{train,val,test}/*.txt``): tab-separated ``frame ped x y``, frames 10
  apart = 0.4 s. Each file is one scene.
- ``gp3 collect`` output (``<dir>/{train,val,test}/<episode>/``, see docs/predictor.md): each
  episode directory holds ``vehicles.npz``, ``pedestrians.npz``, ``ego.npz`` and ``meta.json``
  (format of gp3_ros.world.trajectory_log). Each episode is one scene.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_atomic
from gp3_ros.core.state import PEDESTRIAN, VEHICLE

ETH_UCY_SPLITS = ["eth", "hotel", "univ", "zara1", "zara2"]
PARTS = ["train", "val", "test"]
CLASS_IDS = {"vehicle": VEHICLE, "pedestrian": PEDESTRIAN}
EGO_ID = -1  # id of the ego's own track when it is merged into the vehicles


@dataclass
class SceneGrid:
    """A scene on a dense grid: ``xy[f, a]`` is agent ``a`` at frame ``f`` where ``present``."""

    xy: np.ndarray  # (F, A, 2) float64
    present: np.ndarray  # (F, A) bool
    agent_class: np.ndarray  # (A,) uint8
    agent_ids: np.ndarray  # (A,) int64
    frame0: int = 0


@dataclass
class WindowSet:
    """M windows: target track + neighbour histories (neighbours padded to K with invalid)."""

    node_xy: np.ndarray  # (M, H + T, 2) float32, world frame; index H - 1 is now
    node_class: np.ndarray  # (M,) uint8
    nb_xy: np.ndarray  # (M, K, H, 2) float32
    nb_valid: np.ndarray  # (M, K, H) bool
    nb_class: np.ndarray  # (M, K) uint8
    scene: np.ndarray  # (M,) int32, index into ``scene_names``
    frame: np.ndarray  # (M,) int64, frame index of "now"
    agent: np.ndarray  # (M,) int64, agent id
    history: int
    scene_names: list[str]

    def __len__(self) -> int:
        return int(self.node_xy.shape[0])

    @property
    def horizon(self) -> int:
        return int(self.node_xy.shape[1] - self.history)

    def subset(self, idx: np.ndarray) -> "WindowSet":
        return WindowSet(self.node_xy[idx], self.node_class[idx], self.nb_xy[idx],
                         self.nb_valid[idx], self.nb_class[idx], self.scene[idx], self.frame[idx],
                         self.agent[idx], self.history, list(self.scene_names))

    def save(self, path: str | Path) -> None:
        """Compressed ``.npz`` of plain arrays (loaded without pickle), written atomically."""
        arrays = {f.name: getattr(self, f.name) for f in fields(self)
                  if f.name not in ("history", "scene_names")}
        write_atomic(path, lambda f: np.savez_compressed(
            f, history=np.int64(self.history), scene_names=np.array(self.scene_names, dtype=str),
            **arrays))

    @staticmethod
    def load(path: str | Path) -> "WindowSet":
        try:
            with np.load(path, allow_pickle=False) as z:
                d = {k: z[k] for k in z.files}
        except (OSError, ValueError) as e:
            raise InputError(f"window file {path}: not a readable .npz ({e})") from None
        need = [f.name for f in fields(WindowSet)]
        missing = [k for k in need if k not in d]
        if missing:
            raise InputError(f"window file {path}: missing array {missing[0]!r}")
        d["history"] = int(d["history"])
        d["scene_names"] = [str(s) for s in d["scene_names"]]
        return WindowSet(**d)

    @staticmethod
    def concatenate(sets: list["WindowSet"], history: int, horizon: int) -> "WindowSet":
        sets = [s for s in sets if len(s)]
        if not sets:
            return empty_windows(history, horizon)
        k = max(s.nb_xy.shape[1] for s in sets)
        names: list[str] = []
        parts = []
        for s in sets:
            pad = k - s.nb_xy.shape[1]
            nb_xy = np.pad(s.nb_xy, ((0, 0), (0, pad), (0, 0), (0, 0)))
            nb_valid = np.pad(s.nb_valid, ((0, 0), (0, pad), (0, 0)))
            nb_class = np.pad(s.nb_class, ((0, 0), (0, pad)))
            parts.append((s.node_xy, s.node_class, nb_xy, nb_valid, nb_class,
                          s.scene + len(names), s.frame, s.agent))
            names.extend(s.scene_names)
        cols = [np.concatenate(c) for c in zip(*parts)]
        return WindowSet(*cols, history=history, scene_names=names)


def empty_windows(history: int, horizon: int, k: int = 1) -> WindowSet:
    return WindowSet(np.zeros((0, history + horizon, 2), np.float32), np.zeros(0, np.uint8),
                     np.zeros((0, k, history, 2), np.float32), np.zeros((0, k, history), bool),
                     np.zeros((0, k), np.uint8), np.zeros(0, np.int32), np.zeros(0, np.int64),
                     np.zeros(0, np.int64), history, [])


def grid_from_rows(frame: np.ndarray, agent_id: np.ndarray, xy: np.ndarray,
                   agent_class: np.ndarray, frame_step: int = 1) -> SceneGrid:
    """Dense grid from observation rows (``frame`` in units of ``frame_step``)."""
    frame = np.asarray(frame)
    if frame.shape[0] == 0:
        return SceneGrid(np.zeros((0, 0, 2)), np.zeros((0, 0), bool), np.zeros(0, np.uint8),
                         np.zeros(0, np.int64))
    f0 = int(np.round(frame.min()))
    fi = np.round((frame - f0) / frame_step).astype(np.int64)
    # Agents are keyed by (class, id) so that a vehicle and a pedestrian may share a number.
    # (ids within +-2**40; the ego's -1 included).
    key = np.asarray(agent_class, np.int64) * (1 << 41) + (np.asarray(agent_id, np.int64)
                                                           + (1 << 40))
    uniq, ai = np.unique(key, return_inverse=True)
    n_f, n_a = int(fi.max()) + 1, uniq.shape[0]
    grid = np.zeros((n_f, n_a, 2))
    present = np.zeros((n_f, n_a), bool)
    grid[fi, ai] = xy
    present[fi, ai] = True
    cls = (uniq >> 41).astype(np.uint8)
    ids = (uniq & ((1 << 41) - 1)) - (1 << 40)
    return SceneGrid(grid, present, cls, ids, f0)


def extract_windows(grid: SceneGrid, history: int, horizon: int, radius: float,
                    max_neighbours: int, target_class: int, neighbour_classes: list[int],
                    scene_name: str = "", frame_stride: int = 1) -> WindowSet:
    """All windows of one scene (targets of ``target_class``; see the module docstring)."""
    h, t_f = history, horizon
    n_f, n_a = grid.present.shape
    if n_f < h + t_f or n_a == 0:
        return empty_windows(h, t_f)
    pres = grid.present
    cs = np.concatenate([np.zeros((1, n_a), np.int64), np.cumsum(pres, axis=0)])
    # full[t] for "now" t in [h-1, n_f-t_f-1]: present over [t-h+1, t+t_f]
    nows = np.arange(h - 1, n_f - t_f)
    nows = nows[(nows - (h - 1)) % frame_stride == 0]
    full = (cs[nows + t_f + 1] - cs[nows - h + 1]) == (h + t_f)
    full &= (grid.agent_class == target_class)[None, :]
    nb_ok_class = np.isin(grid.agent_class, np.asarray(neighbour_classes, np.uint8))
    out = []
    r2 = radius * radius
    for row, t in enumerate(nows):
        tgt = np.flatnonzero(full[row])
        if tgt.size == 0:
            continue
        cand = np.flatnonzero(pres[t] & nb_ok_class)
        node = grid.xy[t - h + 1: t + t_f + 1, tgt].transpose(1, 0, 2)  # (m, H+T, 2)
        cxy = grid.xy[t - h + 1: t + 1, cand].transpose(1, 0, 2)  # (c, H, 2)
        cval = pres[t - h + 1: t + 1, cand].T  # (c, H)
        cval = np.cumprod(cval[:, ::-1], axis=1)[:, ::-1].astype(bool)  # contiguous recent part
        d2 = ((node[:, None, :h] - cxy[None]) ** 2).sum(-1)  # (m, c, H)
        near = ((d2 <= r2) & cval[None]).any(-1)
        near &= tgt[:, None] != cand[None, :]
        k_here = int(near.sum(1).max()) if cand.size else 0
        k = max(1, min(max_neighbours, k_here))
        m = tgt.size
        nb_xy = np.zeros((m, k, h, 2), np.float32)
        nb_valid = np.zeros((m, k, h), bool)
        nb_class = np.zeros((m, k), np.uint8)
        if k_here:
            dnow = np.where(near, d2[:, :, -1], np.inf)
            order = np.argsort(dnow, axis=1, kind="stable")[:, :k]  # (m, k)
            sel_ok = np.take_along_axis(near, order, 1)
            nb_xy[:] = cxy[order]
            nb_valid[:] = cval[order] & sel_ok[..., None]
            nb_class[:] = grid.agent_class[cand][order]
            nb_xy[~nb_valid] = 0.0
        out.append(WindowSet(node.astype(np.float32), grid.agent_class[tgt].copy(), nb_xy,
                             nb_valid, nb_class, np.zeros(m, np.int32),
                             np.full(m, grid.frame0 + t, np.int64), grid.agent_ids[tgt].copy(),
                             h, [scene_name]))
    if not out:
        return empty_windows(h, t_f)
    res = WindowSet.concatenate(out, h, t_f)
    res.scene[:] = 0
    res.scene_names = [scene_name]
    return res


# ----------------------------------------------------------------------------------- ETH / UCY
def read_eth_ucy_file(path: Path) -> SceneGrid:
    """One ETH/UCY scene file as a grid (all pedestrians)."""
    try:
        data = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except (OSError, ValueError) as e:
        raise InputError(f"ETH/UCY file {path}: cannot be parsed ({e})") from None
    if data.shape[0] and data.shape[1] != 4:
        raise InputError(f"ETH/UCY file {path}: {data.shape[1]} columns, expected 4 "
                         "(frame, pedestrian, x, y)")
    ok = np.isfinite(data).all(1)
    data = data[ok]
    return grid_from_rows(data[:, 0], data[:, 1].astype(np.int64), data[:, 2:4],
                          np.full(data.shape[0], PEDESTRIAN, np.uint8), frame_step=10)


def eth_ucy_files(root: str | Path, split: str, part: str) -> list[Path]:
    root = Path(root)
    if split not in ETH_UCY_SPLITS:
        raise InputError(f"--split = {split!r} must be one of {ETH_UCY_SPLITS}")
    if part not in PARTS:
        raise InputError(f"part = {part!r} must be one of {PARTS}")
    d = root / split / part
    files = sorted(d.glob("*.txt"))
    if not files:
        raise InputError(f"ETH/UCY: no .txt files in {d}")
    return files


def load_eth_ucy(root: str | Path, split: str, part: str, history: int, horizon: int,
                 radius: float, max_neighbours: int) -> WindowSet:
    """Windows of one ETH/UCY leave-one-out split and part (train / val / test)."""
    sets = []
    for f in eth_ucy_files(root, split, part):
        g = read_eth_ucy_file(f)
        sets.append(extract_windows(g, history, horizon, radius, max_neighbours, PEDESTRIAN,
                                    [PEDESTRIAN], scene_name=f.stem))
    return WindowSet.concatenate(sets, history, horizon)


# --------------------------------------------------------------------------- gp3 collect logs
LOG_COLUMNS = ("frame", "agent_id", "x", "y")


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise InputError(f"trajectory log {path}: not a readable .npz ({e})") from None
    for c in LOG_COLUMNS:
        if c not in d:
            raise InputError(f"trajectory log {path}: missing column {c!r}")
    return d


def read_episode(episode_dir: str | Path, include_ego: bool = True) -> SceneGrid:
    """One ``gp3 collect`` episode (vehicles + pedestrians [+ ego as a vehicle]) as a grid."""
    d = Path(episode_dir)
    if not (d / "meta.json").is_file():
        raise InputError(f"episode {d}: meta.json missing (not a finished trajectory log)")
    rows = []
    for name, cls in (("vehicles.npz", VEHICLE), ("pedestrians.npz", PEDESTRIAN),
                      ("ego.npz", VEHICLE)):
        p = d / name
        if name == "ego.npz" and not include_ego:
            continue
        if not p.is_file():
            if name == "ego.npz":
                continue
            raise InputError(f"episode {d}: {name} missing")
        z = _read_npz(p)
        ids = z["agent_id"].astype(np.int64)
        if name == "ego.npz":
            ids = np.full(ids.shape, EGO_ID, np.int64)
        rows.append((z["frame"].astype(np.int64), ids, np.stack([z["x"], z["y"]], 1),
                     np.full(ids.shape, cls, np.uint8)))
    frame, ids, xy, cls = (np.concatenate(c) for c in zip(*rows))
    return grid_from_rows(frame, ids, xy, cls, frame_step=1)


def episode_dirs(data_dir: str | Path, part: str) -> list[Path]:
    """Finished episode directories of one part of a ``gp3 collect`` output."""
    root = Path(data_dir)
    if part not in PARTS:
        raise InputError(f"split = {part!r} must be one of {PARTS}")
    if not root.is_dir():
        raise InputError(f"--data {root}: not a directory")
    d = root / part
    eps = sorted(p.parent for p in d.glob("*/meta.json"))
    if not eps:
        raise InputError(f"--data {root}: no finished episodes in {d}")
    return eps


def load_collect(data_dir: str | Path, part: str, target_class: str, history: int,
                 horizon: int, radius: float, max_neighbours: int,
                 neighbour_classes: list[str], include_ego: bool = True) -> WindowSet:
    """Windows of one part (train / val / test) of a ``gp3 collect`` output."""
    sets = []
    for ep in episode_dirs(data_dir, part):
        g = read_episode(ep, include_ego=include_ego)
        sets.append(extract_windows(g, history, horizon, radius, max_neighbours,
                                    CLASS_IDS[target_class],
                                    [CLASS_IDS[c] for c in neighbour_classes],
                                    scene_name=f"{part}/{ep.name}"))
    return WindowSet.concatenate(sets, history, horizon)


def episode_meta(episode_dir: str | Path) -> dict:
    return json.loads((Path(episode_dir) / "meta.json").read_text())
