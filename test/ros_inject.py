"""Test helper (a separate process): publish malformed inputs to the stack's nodes until each
has said why it rejected them on /diagnostics; print those statuses as JSON on stdout."""

from __future__ import annotations

import json
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from gp3_ros.core.state import EgoState
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.common import message_class, qos
from gp3_ros.prediction.interface import PredictedTrajectories

WANTED = {("gp3/trajectory_prediction_node", "non-finite"),
          ("gp3/trajectory_prediction_node", "unknown object class 9"),
          ("gp3/future_mask_node", "frame_id 'odom'"),
          ("gp3/planner_node", "expected 8UC15"),
          ("gp3/planner_node", "bytes with step")}


def bad_messages(ns: int) -> list[tuple[C.Topic, object]]:
    ego = M.ego_to_msg(EgoState(np.nan, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0), 0, 0, ns)
    rows = np.zeros(2, M.OBJECT_DTYPE)
    rows["id"] = [1, 2]
    rows["class"] = [0, 9]
    objects = M.table_to_cloud(rows, ns)
    pred = PredictedTrajectories.empty()
    pred.origin_xy = np.zeros((0, 2))
    predictions = M.predictions_to_msg(pred, ns)
    predictions.header.frame_id = "odom"
    wrong_channels = M.layers_to_image(np.zeros((14, 192, 192), np.uint8), ns)
    short = M.layers_to_image(np.zeros((15, 192, 192), np.uint8), ns)
    short.data = short.data[:1000]
    return [(C.EGO_STATE, ego), (C.OBJECTS, objects), (C.PREDICTIONS, predictions),
            (C.CONTEXT_PAST, wrong_channels), (C.CONTEXT_PAST, short)]


def main() -> int:
    rclpy.init()
    node = Node("gp3_test_injector")
    seen: list[dict] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: seen.extend(
        {"name": s.name, "level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes)
         else int(s.level), "message": s.message} for s in m.status), 100)
    pubs = {t.name: node.create_publisher(message_class(t.type_name), t.name, qos(t))
            for t in (C.EGO_STATE, C.OBJECTS, C.PREDICTIONS, C.CONTEXT_PAST)}
    deadline = time.monotonic() + 180
    ns = 1_000_000_000
    try:
        while time.monotonic() < deadline:
            for t, msg in bad_messages(ns):
                pubs[t.name].publish(msg)
            ns += 100_000_000
            end = time.monotonic() + 0.3
            while time.monotonic() < end:
                rclpy.spin_once(node, timeout_sec=0.05)
            got = {(d["name"], w) for d in seen for n, w in WANTED
                   if d["name"] == n and w in d["message"]}
            if got >= WANTED:
                break
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(seen))
    return 0


if __name__ == "__main__":
    sys.exit(main())
