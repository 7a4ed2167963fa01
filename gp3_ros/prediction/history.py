"""Per-agent position history, fed every simulation step, read at the predictor's spacing.

The world (offline) and the prediction node (ROS) both push one :class:`AgentArray` per 0.1 s step;
:meth:`TrackHistory.histories` returns the last ``length`` positions of every agent present now,
``stride`` steps apart, ending at now (the paper's 4-step spacing "processed as though
consecutive").

Storage is a ring buffer with one persistent slot per track id, so both ``push`` and ``histories``
are a handful of vectorised numpy operations whatever the number of agents (no per-agent Python
loop, no per-frame id matching). Slots of tracks unseen for a whole window are recycled.
"""

from __future__ import annotations

import numpy as np

from gp3_ros.core.state import AgentArray
from gp3_ros.prediction.interface import AgentHistories


class TrackHistory:
    def __init__(self, length: int = 8, stride: int = 4, dt_step: float = 0.1, capacity: int = 64):
        if length < 1 or stride < 1:
            raise ValueError("length and stride must be >= 1")
        self.length = length
        self.stride = stride
        self.dt = stride * dt_step
        self.window = (length - 1) * stride + 1
        self._capacity = max(1, capacity)
        self.reset()

    def reset(self) -> None:
        self._known_ids = np.zeros(0, np.int64)  # sorted ids that own a slot
        self._known_slots = np.zeros(0, np.int64)  # slot of each known id
        self._free = list(range(self._capacity))[::-1]
        self._xy = np.zeros((self._capacity, self.window, 2))
        self._seen = np.zeros((self._capacity, self.window), bool)
        self._cls = np.zeros(self._capacity, np.uint8)
        self._frames = 0
        self._now_ids = np.zeros(0, np.int64)
        self._now_slots = np.zeros(0, np.int64)

    def _grow(self, needed: int) -> None:
        old = self._capacity
        new = max(needed, 2 * old)
        self._xy = np.concatenate([self._xy, np.zeros((new - old, self.window, 2))])
        self._seen = np.concatenate([self._seen, np.zeros((new - old, self.window), bool)])
        self._cls = np.concatenate([self._cls, np.zeros(new - old, np.uint8)])
        self._free = list(range(old, new))[::-1] + self._free
        self._capacity = new

    def _recycle(self) -> None:
        """Free the slots of tracks not seen during the whole window."""
        dead = ~self._seen[self._known_slots].any(axis=1)
        if dead.any():
            self._free.extend(self._known_slots[dead].tolist())
            self._known_ids = self._known_ids[~dead]
            self._known_slots = self._known_slots[~dead]

    def _slots_for(self, ids: np.ndarray) -> np.ndarray:
        pos = np.searchsorted(self._known_ids, ids)
        pos_c = np.minimum(pos, max(len(self._known_ids) - 1, 0))
        hit = (self._known_ids[pos_c] == ids) if len(self._known_ids) else np.zeros(len(ids), bool)
        if not hit.all():
            new_ids = ids[~hit]
            if len(new_ids) > len(self._free):
                self._recycle()
            if len(new_ids) > len(self._free):
                self._grow(self._capacity + len(new_ids) - len(self._free))
            new_slots = np.array([self._free.pop() for _ in range(len(new_ids))], np.int64)
            self._xy[new_slots] = 0.0
            self._seen[new_slots] = False
            ids_all = np.concatenate([self._known_ids, new_ids])
            slots_all = np.concatenate([self._known_slots, new_slots])
            order = np.argsort(ids_all, kind="stable")
            self._known_ids, self._known_slots = ids_all[order], slots_all[order]
            pos = np.searchsorted(self._known_ids, ids)
        return self._known_slots[pos]

    def push(self, agents: AgentArray, agent_class: np.ndarray | int) -> None:
        """Append this step's agents (``agent_class`` per agent or one value for all)."""
        cls = np.broadcast_to(np.asarray(agent_class, np.uint8), (len(agents),))
        order = np.argsort(agents.ids, kind="stable")
        ids = agents.ids[order].astype(np.int64)
        if len(ids) and np.any(ids[1:] == ids[:-1]):
            raise ValueError("TrackHistory.push: duplicate agent ids in one frame")
        col = self._frames % self.window
        self._seen[:, col] = False
        slots = self._slots_for(ids)
        self._xy[slots, col] = agents.xy[order]
        self._seen[slots, col] = True
        self._cls[slots] = cls[order]
        self._now_ids, self._now_slots = ids, slots
        self._frames += 1
        if self._frames % self.window == 0:
            self._recycle()

    def histories(self) -> AgentHistories:
        """Histories of the agents present in the newest frame (empty if nothing was pushed)."""
        newest = self._frames - 1
        frame = newest - self.stride * np.arange(self.length - 1, -1, -1)  # oldest ... now
        exists = frame >= 0
        cols = np.mod(frame, self.window)
        xy = self._xy[self._now_slots[:, None], cols[None, :]]
        valid = self._seen[self._now_slots[:, None], cols[None, :]] & exists[None, :]
        xy = np.where(valid[..., None], xy, 0.0)
        # An agent that vanished and came back has a gap: keep only the contiguous recent part.
        contiguous = np.cumprod(valid[:, ::-1], axis=1)[:, ::-1].astype(bool)
        return AgentHistories(self._now_ids.copy(), self._cls[self._now_slots].copy(), xy,
                              contiguous, self.dt)
