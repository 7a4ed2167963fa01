"""The world state at one instant, as plain numpy arrays.

This is the contract between the world (SUMO side), the observation builder, the predictor and the
ROS nodes: the offline environment builds a :class:`WorldState` from libsumo, the ROS pipeline
rebuilds the same object from messages, and both feed it to the same observation code.

Conventions (everywhere in gp3_ros):
- World frame = the SUMO network frame, metres, x east, y north (ENU).
- Yaw in radians, counter-clockwise from +x. (SUMO's angle is degrees clockwise from north:
  ``yaw = radians(90 - angle)``.)
- Positions are the centre of the vehicle's bounding box, not SUMO's front bumper.
- Agent ids are stable unsigned integers (the world maps SUMO's string ids to them once).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

VEHICLE = 0
PEDESTRIAN = 1
CLASS_NAMES = {VEHICLE: "vehicle", PEDESTRIAN: "pedestrian"}

LIGHT_GREEN = 0
LIGHT_YELLOW = 1
LIGHT_RED = 2
LIGHT_NAMES = {LIGHT_GREEN: "green", LIGHT_YELLOW: "yellow", LIGHT_RED: "red"}


@dataclass
class AgentArray:
    """N agents of one class. All arrays have length N."""

    ids: np.ndarray  # (N,) int64, stable track ids
    xy: np.ndarray  # (N, 2) float64, box centre, world frame
    yaw: np.ndarray  # (N,) float64, rad
    speed: np.ndarray  # (N,) float64, m/s (signed along yaw)
    length: np.ndarray  # (N,) float64, m
    width: np.ndarray  # (N,) float64, m

    @staticmethod
    def empty() -> "AgentArray":
        z = np.zeros(0)
        return AgentArray(np.zeros(0, np.int64), np.zeros((0, 2)), z.copy(), z.copy(), z.copy(),
                          z.copy())

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def select(self, mask: np.ndarray) -> "AgentArray":
        return AgentArray(self.ids[mask], self.xy[mask], self.yaw[mask], self.speed[mask],
                          self.length[mask], self.width[mask])

    def velocity(self) -> np.ndarray:
        """(N, 2) world-frame velocity."""
        return self.speed[:, None] * np.stack([np.cos(self.yaw), np.sin(self.yaw)], axis=1)


@dataclass
class StopLines:
    """M stop-line segments (traffic-light links or stop signs) with a state each."""

    segments: np.ndarray  # (M, 2, 2) float64: [[x0, y0], [x1, y1]] per line, world frame
    state: np.ndarray  # (M,) int8: LIGHT_GREEN / LIGHT_YELLOW / LIGHT_RED (stop signs: LIGHT_RED)

    @staticmethod
    def empty() -> "StopLines":
        return StopLines(np.zeros((0, 2, 2)), np.zeros(0, np.int8))

    def __len__(self) -> int:
        return int(self.segments.shape[0])


@dataclass
class EgoState:
    """The ego vehicle (box centre) and its last applied controls."""

    x: float
    y: float
    yaw: float
    speed: float  # m/s along yaw
    vx: float  # m/s, ego frame, forward
    vy: float  # m/s, ego frame, left
    steer: float  # last steer command in [-1, 1] (+1 = full right, paper convention)
    throttle: float  # [0, 1]
    brake: float  # [0, 1]
    length: float = 4.5
    width: float = 1.9

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x, self.y])


@dataclass
class WorldState:
    """Everything the observation needs at one 0.1 s step."""

    time: float
    town: str
    ego: EgoState
    vehicles: AgentArray  # background vehicles (ego excluded)
    pedestrians: AgentArray
    lights: StopLines  # traffic-light stop lines with their current colour
    stop_signs: StopLines  # stop-sign lines: LIGHT_RED, or LIGHT_GREEN once the ego obeyed it (not drawn)
    route_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (P, 2) mission route
