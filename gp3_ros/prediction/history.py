"""Per-agent position history, fed every simulation step, read at the predictor's spacing.

The world (offline) and the prediction node (ROS) both push one :class:`AgentArray` per 0.1 s step;
:meth:`TrackHistory.histories` returns the last ``length`` positions of every agent present now,
``stride`` steps apart, ending at now (the paper's 4-step spacing "processed as though
consecutive"). Matching is by track id, vectorised per frame (no per-agent Python loop).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from gp3_ros.core.state import AgentArray
from gp3_ros.prediction.interface import AgentHistories


class TrackHistory:
    def __init__(self, length: int = 8, stride: int = 4, dt_step: float = 0.1):
        if length < 1 or stride < 1:
            raise ValueError("length and stride must be >= 1")
        self.length = length
        self.stride = stride
        self.dt = stride * dt_step
        self._frames: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(
            maxlen=(length - 1) * stride + 1)

    def reset(self) -> None:
        self._frames.clear()

    def push(self, agents: AgentArray, agent_class: np.ndarray | int) -> None:
        """Append this step's agents (``agent_class`` per agent or one value for all)."""
        cls = np.broadcast_to(np.asarray(agent_class, np.uint8), (len(agents),)).copy()
        order = np.argsort(agents.ids, kind="stable")
        self._frames.append((agents.ids[order].astype(np.int64), agents.xy[order].astype(np.float64),
                             cls[order]))

    def histories(self) -> AgentHistories:
        """Histories of the agents present in the newest frame (empty if nothing was pushed)."""
        if not self._frames:
            return AgentHistories(np.zeros(0, np.int64), np.zeros(0, np.uint8),
                                  np.zeros((0, self.length, 2)), np.zeros((0, self.length), bool),
                                  self.dt)
        ids, xy_now, cls = self._frames[-1]
        n = ids.shape[0]
        xy = np.zeros((n, self.length, 2))
        valid = np.zeros((n, self.length), bool)
        xy[:, -1] = xy_now
        valid[:, -1] = True
        frames = list(self._frames)
        for k in range(1, self.length):
            idx = len(frames) - 1 - k * self.stride
            if idx < 0:
                break
            f_ids, f_xy, _ = frames[idx]
            if f_ids.shape[0] == 0 or n == 0:
                continue
            pos = np.searchsorted(f_ids, ids)
            pos_c = np.minimum(pos, f_ids.shape[0] - 1)
            hit = f_ids[pos_c] == ids
            xy[hit, -1 - k] = f_xy[pos_c[hit]]
            valid[hit, -1 - k] = True
        # An agent that vanished and came back has a gap: keep only the contiguous recent part.
        contiguous = np.cumprod(valid[:, ::-1], axis=1)[:, ::-1].astype(bool)
        return AgentHistories(ids, cls, xy, contiguous, self.dt)
