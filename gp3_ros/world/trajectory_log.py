"""Trajectory logging: every agent within sensor range of the ego, every 4 steps (0.4 s).

This is the predictor's training data (the paper records the roaming agent's surroundings every
4 time steps, vehicles and pedestrians in separate sets). On-disk format (docs/ARCHITECTURE.md
"World"), one directory per episode::

    <root>/<name>/vehicles.npz      frame, agent_id (int64), x, y, yaw, speed, length, width (float64)
    <root>/<name>/pedestrians.npz   same columns
    <root>/<name>/ego.npz           the ego's own track, same columns
    <root>/<name>/meta.json         town, density, seed, dt (0.4), sensor_range, frames,
                                    format_version (1), plus episode / part / start_time

``frame`` is the index of the 0.4 s sample within the directory (0, 1, 2, ...). A directory is
written to a hidden temporary name and renamed into place, so a reader never sees half of one.
Long episodes are split every ``max_frames`` samples into ``<name>_partK`` directories, so an
interrupted run loses at most that many frames; :meth:`TrajectoryLog.close` flushes what is held.
Nothing recorded is ever replaced: a log opened on a folder that already holds episodes with its
prefix numbers its episodes on after the last one there (a second ``gp3 drive --trajectories
DIR`` run adds to the first), and writing onto an existing directory is an error.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import atomic_path
from gp3_ros.core.state import AgentArray, WorldState

FORMAT_VERSION = 1
COLUMNS = ("frame", "agent_id", "x", "y", "yaw", "speed", "length", "width")
FILES = ("vehicles", "pedestrians", "ego")


class _Track:
    """Column buffers of one agent class."""

    def __init__(self) -> None:
        self.parts: list[np.ndarray] = []  # each (n, 8) float64; ids/frames exact below 2**53

    def add(self, frame: int, agents: AgentArray, mask: np.ndarray | None = None) -> None:
        a = agents if mask is None else agents.select(mask)
        n = len(a)
        if n == 0:
            return
        block = np.empty((n, 8), np.float64)
        block[:, 0] = frame
        block[:, 1] = a.ids
        block[:, 2:4] = a.xy
        block[:, 4] = a.yaw
        block[:, 5] = a.speed
        block[:, 6] = a.length
        block[:, 7] = a.width
        self.parts.append(block)

    def columns(self) -> dict[str, np.ndarray]:
        data = np.concatenate(self.parts) if self.parts else np.zeros((0, 8))
        out = {"frame": data[:, 0].astype(np.int64), "agent_id": data[:, 1].astype(np.int64)}
        for j, name in enumerate(COLUMNS[2:], start=2):
            out[name] = np.ascontiguousarray(data[:, j])
        return out


class TrajectoryLog:
    """Records a :class:`WorldState` stream into episode directories under ``root``.

    Call :meth:`begin_episode` at each world reset, :meth:`record` after every 0.1 s step (it keeps
    one step in ``stride``), :meth:`end_episode` when the episode ends, :meth:`close` at the end.
    """

    def __init__(self, root: str | Path, town: str, density: str, sensor_range: float = 50.0,
                 stride: int = 4, dt_step: float = 0.1, max_frames: int = 500,
                 prefix: str = "ep") -> None:
        if sensor_range <= 0 or stride < 1 or max_frames < 1:
            raise InputError(f"TrajectoryLog: sensor_range = {sensor_range}, stride = {stride}, "
                             f"max_frames = {max_frames} must be positive")
        self.root = Path(root)
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise InputError(f"{self.root}: cannot create the trajectory log directory "
                             f"({e.strerror or e})") from None
        self.town, self.density = town, density
        self.sensor_range = float(sensor_range)
        self.stride, self.dt = int(stride), stride * dt_step
        self.max_frames = int(max_frames)
        self.prefix = prefix
        self.written: list[Path] = []
        self._open = False
        #: the last episode number already in ``root`` under this prefix (-1: none); automatic
        #: numbering continues after it, so a second run into the same folder replaces nothing
        self._episode = self.last_episode_on_disk()

    def last_episode_on_disk(self) -> int:
        pat = re.compile(re.escape(self.prefix) + r"(\d{6})(_part\d{3})?$")
        found = [int(m.group(1)) for d in self.root.iterdir()
                 if d.is_dir() and (m := pat.match(d.name))]
        return max(found, default=-1)

    # --- episode lifecycle -----------------------------------------------------------------
    def begin_episode(self, seed: int, episode: int | None = None) -> None:
        if self._open:
            self.end_episode()
        self._episode = self._episode + 1 if episode is None else int(episode)
        self._seed = int(seed)
        self._part = 0
        self._step = 0
        self._open = True
        self._new_buffers()

    def _new_buffers(self) -> None:
        self._tracks = {k: _Track() for k in FILES}
        self._frames = 0
        self._start_time: float | None = None

    def record(self, state: WorldState, ego_id: int = 0) -> bool:
        """Feed one simulation step; returns True when this step was sampled. ``ego_id`` is the
        ego's track id (DrivingWorld.ego_id) written into ego.npz."""
        if not self._open:
            raise RuntimeError("TrajectoryLog.record before begin_episode")
        take = self._step % self.stride == 0
        self._step += 1
        if not take:
            return False
        if self._start_time is None:
            self._start_time = float(state.time)
        f = self._frames
        ego = state.ego
        r2 = self.sensor_range ** 2
        for key, agents in (("vehicles", state.vehicles), ("pedestrians", state.pedestrians)):
            if len(agents):
                d = agents.xy - np.array([ego.x, ego.y])
                self._tracks[key].add(f, agents, (d * d).sum(axis=1) <= r2)
        self._tracks["ego"].add(f, AgentArray(
            np.array([ego_id], np.int64), np.array([[ego.x, ego.y]]),
            np.array([ego.yaw]), np.array([ego.speed]), np.array([ego.length]),
            np.array([ego.width])))
        self._frames += 1
        if self._frames >= self.max_frames:
            self._flush()
            self._part += 1
        return True

    def end_episode(self) -> Path | None:
        """Write what the episode holds (nothing if no frame was sampled)."""
        if not self._open:
            return None
        path = self._flush()
        self._open = False
        return path

    def close(self) -> None:
        self.end_episode()

    def __enter__(self) -> "TrajectoryLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # --- writing ---------------------------------------------------------------------------
    def _flush(self) -> Path | None:
        if self._frames == 0:
            self._new_buffers()
            return None
        name = f"{self.prefix}{self._episode:06d}"
        if self._part or self._frames >= self.max_frames:
            name += f"_part{self._part:03d}"
        meta = {"town": self.town, "density": self.density, "seed": self._seed, "dt": self.dt,
                "sensor_range": self.sensor_range, "frames": self._frames,
                "format_version": FORMAT_VERSION, "episode": self._episode, "part": self._part,
                "start_time": self._start_time}
        path = write_trajectory_dir(self.root / name,
                                    {k: t.columns() for k, t in self._tracks.items()}, meta,
                                    replace=False)
        self.written.append(path)
        self._new_buffers()
        return path


def write_trajectory_dir(path: Path, tables: dict[str, dict[str, np.ndarray]],
                         meta: dict, replace: bool = True) -> Path:
    """Write one episode directory atomically (:func:`gp3_ros.core.files.atomic_path`).
    ``replace=False``: an existing directory there is an ``InputError`` (never overwritten)."""
    path = Path(path)
    if not replace and path.exists():
        raise InputError(f"{path}: a trajectory log is already there (not replaced)")
    with atomic_path(path, directory=True) as tmp:
        for key in FILES:
            cols = tables.get(key) or {c: np.zeros(0, np.int64 if c in ("frame", "agent_id")
                                                    else np.float64) for c in COLUMNS}
            np.savez(tmp / f"{key}.npz", **{c: cols[c] for c in COLUMNS})
        (tmp / "meta.json").write_text(json.dumps(meta, indent=2))
    return path


def load_trajectory_log(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Read one episode directory: ``{"vehicles": cols, "pedestrians": cols, "ego": cols,
    "meta": meta_dict}``. Raises InputError for a missing or malformed directory."""
    p = Path(path)
    meta_p = p / "meta.json"
    if not meta_p.is_file():
        raise InputError(f"{p}: not a trajectory log directory (no meta.json)")
    try:
        meta = json.loads(meta_p.read_text())
    except json.JSONDecodeError:
        raise InputError(f"{meta_p}: malformed JSON") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise InputError(f"{meta_p}: format_version = {meta.get('format_version')!r}, "
                         f"expected {FORMAT_VERSION}")
    out: dict = {"meta": meta}
    for key in FILES:
        f = p / f"{key}.npz"
        if not f.is_file():
            raise InputError(f"{f}: missing")
        try:
            with np.load(f, allow_pickle=False) as z:
                cols = {c: z[c] for c in COLUMNS}
        except (KeyError, ValueError, OSError) as e:
            raise InputError(f"{f}: malformed ({e})") from None
        n = {v.shape for v in cols.values()}
        if len(n) != 1:
            raise InputError(f"{f}: columns of unequal length")
        out[key] = cols
    return out


def list_trajectory_logs(root: str | Path) -> list[Path]:
    """Episode directories under ``root`` (hidden temporaries excluded), sorted."""
    r = Path(root)
    return sorted(d for d in r.iterdir() if d.is_dir() and not d.name.startswith(".")
                  and (d / "meta.json").is_file()) if r.is_dir() else []
