"""The topic contract of the gp3_ros stack: every topic's name, type, frame, rate, QoS and role.

One table used by the nodes (to create publishers and subscriptions), the recorder (what to
record, with which offered QoS), the stack launcher (who must be subscribed before the world
starts) and the tests that keep ``msg_docs/topics.md`` in step. Pure Python: no rclpy.

Every header's stamp is the sim time of the world state the message derives from, copied
downstream unchanged (the command for step t carries step t's stamp).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gp3_ros.core.errors import InputError

#: the safe-stop command [acc, steer]: full brake, straight
STOP_ACTION = np.array([-1.0, 0.0])
#: one simulation step in stamp nanoseconds
STEP_NS = 100_000_000


def time_to_ns(t: float) -> int:
    """Sim time (s) -> integer nanoseconds (the stamp every header carries)."""
    return int(round(float(t) * 1e9))


#: frames: the SUMO network frame (ENU, metres), the ego box centre, and the BEV crop
FRAME_MAP = "map"
FRAME_EGO = "base_link"
FRAME_BEV = "gp3_bev"


@dataclass(frozen=True)
class Topic:
    name: str
    type_name: str  # pkg/msg/Type
    publisher: str  # node name (or "-" when several)
    frame: str
    rate: str
    reliability: str = "reliable"
    durability: str = "volatile"
    depth: int = 10
    doc: str = ""

    @property
    def package(self) -> str:
        return self.type_name.split("/")[0]

    @property
    def message_name(self) -> str:
        return self.type_name.split("/")[-1]


CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", "sim_bridge_node", "-", "10 Hz (every step)",
              doc="sim time of the current world state")
ODOMETRY = Topic("/gp3/ego/odometry", "nav_msgs/msg/Odometry", "sim_bridge_node",
                 f"{FRAME_MAP} -> {FRAME_EGO}", "10 Hz",
                 doc="ego pose (box centre) and body-frame velocity, for viewers and tools")
EGO_STATE = Topic("/gp3/ego/state", "sensor_msgs/msg/PointCloud2", "sim_bridge_node", FRAME_MAP,
                  "10 Hz", doc="one-row table: the exact ego state (float64) and step counters")
OBJECTS = Topic("/gp3/perception/objects", "sensor_msgs/msg/PointCloud2", "sim_bridge_node",
                FRAME_MAP, "10 Hz", doc="tracked objects table: vehicles and pedestrians")
ROUTE = Topic("/gp3/mission/route", "nav_msgs/msg/Path", "sim_bridge_node", FRAME_MAP,
              "on change", durability="transient_local", depth=1,
              doc="the mission route polyline being driven")
STOP_LINES = Topic("/gp3/map/stop_lines", "sensor_msgs/msg/PointCloud2", "sim_bridge_node",
                   FRAME_MAP, "10 Hz", doc="traffic-light and stop-sign lines with their states")
CONTEXT_PAST = Topic("/gp3/bev/context_past", "sensor_msgs/msg/Image", "sim_bridge_node",
                     FRAME_BEV, "10 Hz",
                     doc="O_c + O_p layers, 8UC<n> channels last (15 by default)")
ROUTE_METRICS = Topic("/gp3/metrics/routes", "diagnostic_msgs/msg/DiagnosticArray",
                      "sim_bridge_node", "-", "when a route ends", depth=100,
                      doc="per-route driving metrics (one status per finished route)")
PREDICTIONS = Topic("/gp3/prediction/trajectories", "sensor_msgs/msg/PointCloud2",
                    "trajectory_prediction_node", FRAME_MAP, "2.5 Hz (prediction.every_steps)",
                    doc="predicted trajectories table (long format, with uncertainty)")
FUTURE = Topic("/gp3/bev/future", "sensor_msgs/msg/Image", "future_mask_node", FRAME_BEV, "10 Hz",
               doc="O_f layers, 8UC<n> channels last (6 by default)")
COMMAND = Topic("/gp3/control/command", "geometry_msgs/msg/Vector3Stamped", "planner_node",
                FRAME_EGO, "10 Hz", doc="x = acc in [-1, 1] (> 0 throttle, < 0 brake), "
                "y = steer in [-1, 1] (+1 full right), z = 0")
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "-", "-",
                    "1 Hz per node (of sim time) + transitions", depth=100,
                    doc="each node's status with its counters; transitions (fallback, safe "
                    "stop, recovery) and rejected inputs at once")
VIZ_OBJECTS = Topic("/gp3/viz/objects", "visualization_msgs/msg/MarkerArray", "sim_bridge_node",
                    FRAME_MAP, "10 Hz", doc="boxes of the tracked objects and the ego")
VIZ_PREDICTIONS = Topic("/gp3/viz/predictions", "visualization_msgs/msg/MarkerArray",
                        "trajectory_prediction_node", FRAME_MAP, "2.5 Hz",
                        doc="predicted paths as line strips")
VIZ_FUTURE = Topic("/gp3/viz/future_occupancy", "nav_msgs/msg/OccupancyGrid", "future_mask_node",
                   FRAME_MAP, "10 Hz",
                   doc="max over the O_f layers, 0..100, placed on the map under the crop")
VIZ_BEV = Topic("/gp3/viz/bev", "sensor_msgs/msg/Image", "planner_node", FRAME_BEV,
                "1 Hz (viz_every_steps)",
                doc="rgb8 colour composite of the observation the planner drove from")

TOPICS: list[Topic] = [CLOCK, ODOMETRY, EGO_STATE, OBJECTS, ROUTE, STOP_LINES, CONTEXT_PAST,
                       ROUTE_METRICS, PREDICTIONS, FUTURE, COMMAND, DIAGNOSTICS, VIZ_OBJECTS,
                       VIZ_PREDICTIONS, VIZ_FUTURE, VIZ_BEV]
BY_NAME = {t.name: t for t in TOPICS}

#: the executables in lib/gp3_ros, one node each
NODE_EXECUTABLES = ("sim_bridge_node", "trajectory_prediction_node", "future_mask_node",
                    "planner_node", "recorder_node")


def topic(name: str) -> Topic:
    if name not in BY_NAME:
        raise InputError(f"topic {name!r} is not in the contract (known: "
                         f"{', '.join(sorted(BY_NAME))})")
    return BY_NAME[name]
