"""Message <-> core conversions: pure functions, no ROS graph (only the message classes).

Every node converts through this module and nothing else, and each ``*_from_msg`` validates what
it reads (sizes, finiteness, frame, classes) and raises :class:`InputError` with a one-line reason,
which the node logs and reports on ``/diagnostics`` instead of crashing.

Tables ride in ``sensor_msgs/PointCloud2``: one "point" per row, named fields (float64 where the
core is float64, so values cross bit for bit; ids as UINT32), little-endian, packed; they load
zero-copy into numpy structured arrays. Layer stacks ride in ``sensor_msgs/Image`` with encoding
``8UC<n>``, channels last. Stamps are integer nanoseconds of sim time (``time_to_ns``).
"""

from __future__ import annotations

import array
import json
import math

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseStamped, Vector3Stamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, PointCloud2, PointField
from std_msgs.msg import Header
from visualization_msgs.msg import Marker, MarkerArray

from gp3_ros.core.errors import InputError
from gp3_ros.core.state import (CLASS_NAMES, PEDESTRIAN, VEHICLE, AgentArray, EgoState,
                                StopLines, WorldState)
from gp3_ros.nodes.contract import (FRAME_BEV, FRAME_EGO, FRAME_MAP, STOP_ACTION,  # noqa: F401
                                    time_to_ns)
from gp3_ros.observation.measurements import measurements  # noqa: F401  (O_m, the planner's)
from gp3_ros.policy.layout import network_layout
from gp3_ros.prediction.interface import PredictedTrajectories

# ----------------------------------------------------------------------------- tables
EGO_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("yaw", "<f8"), ("speed", "<f8"),
                      ("vx", "<f8"), ("vy", "<f8"), ("steer", "<f8"), ("throttle", "<f8"),
                      ("brake", "<f8"), ("length", "<f8"), ("width", "<f8"), ("step", "<u4"),
                      ("episode", "<u4")])
OBJECT_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("yaw", "<f8"),
                         ("speed", "<f8"), ("length", "<f8"), ("width", "<f8"), ("id", "<u4"),
                         ("class", "u1")])
PREDICTION_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("sigma", "<f8"),
                             ("confidence", "<f8"), ("t", "<f4"), ("id", "<u4"),
                             ("class", "u1"), ("mode", "u1"), ("step", "u1")])
STOP_LINE_DTYPE = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("x0", "<f8"),
                            ("y0", "<f8"), ("x1", "<f8"), ("y1", "<f8"), ("state", "u1"),
                            ("kind", "u1")])
#: stop-line kinds
LIGHT_LINE, STOP_SIGN_LINE = 0, 1

_POINTFIELD = {np.dtype("i1"): PointField.INT8, np.dtype("u1"): PointField.UINT8,
               np.dtype("<i2"): PointField.INT16, np.dtype("<u2"): PointField.UINT16,
               np.dtype("<i4"): PointField.INT32, np.dtype("<u4"): PointField.UINT32,
               np.dtype("<f4"): PointField.FLOAT32, np.dtype("<f8"): PointField.FLOAT64}



def stamp_msg(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def stamp_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def header(ns: int, frame: str) -> Header:
    return Header(stamp=stamp_msg(ns), frame_id=frame)


def _check_frame(msg, frame: str, what: str) -> None:
    if msg.header.frame_id != frame:
        raise InputError(f"{what}: frame_id {msg.header.frame_id!r} is not {frame!r}")


def table_to_cloud(rows: np.ndarray, ns: int, frame: str = FRAME_MAP) -> PointCloud2:
    """A structured array as a PointCloud2 (one point per row, packed little-endian)."""
    dt = rows.dtype
    msg = PointCloud2(header=header(ns, frame), height=1, width=int(rows.shape[0]),
                      is_bigendian=False, point_step=dt.itemsize,
                      row_step=dt.itemsize * int(rows.shape[0]), is_dense=True)
    msg.fields = [PointField(name=n, offset=dt.fields[n][1], datatype=_POINTFIELD[dt.fields[n][0]],
                             count=1) for n in dt.names]
    msg.data = array.array("B", np.ascontiguousarray(rows).tobytes())
    return msg


def cloud_to_table(msg: PointCloud2, dtype: np.dtype, what: str,
                   frame: str = FRAME_MAP) -> np.ndarray:
    """The rows of a PointCloud2 written by :func:`table_to_cloud` with ``dtype``; validated."""
    _check_frame(msg, frame, what)
    got = [(f.name, f.offset, f.datatype, f.count) for f in msg.fields]
    want = [(n, dtype.fields[n][1], _POINTFIELD[dtype.fields[n][0]], 1) for n in dtype.names]
    if got != want:
        raise InputError(f"{what}: fields {[g[0] for g in got]} do not match the contract "
                         f"{list(dtype.names)}")
    if msg.is_bigendian or msg.point_step != dtype.itemsize:
        raise InputError(f"{what}: point_step {msg.point_step} / big-endian {msg.is_bigendian}, "
                         f"expected {dtype.itemsize} little-endian")
    n = int(msg.width) * int(msg.height)
    if msg.row_step != msg.point_step * msg.width or len(msg.data) != n * dtype.itemsize:
        raise InputError(f"{what}: {len(msg.data)} data bytes for {n} rows of "
                         f"{dtype.itemsize} (row_step {msg.row_step})")
    rows = np.frombuffer(msg.data, dtype)
    for name in dtype.names:
        if dtype.fields[name][0].kind == "f" and not np.isfinite(rows[name]).all():
            raise InputError(f"{what}: field {name!r} has non-finite values")
    return rows


# ----------------------------------------------------------------------------- ego
def ego_to_msg(ego: EgoState, step: int, episode: int, ns: int) -> PointCloud2:
    row = np.zeros(1, EGO_DTYPE)
    for k in ("x", "y", "yaw", "speed", "vx", "vy", "steer", "throttle", "brake", "length",
              "width"):
        row[k] = getattr(ego, k)
    row["step"], row["episode"] = step, episode
    return table_to_cloud(row, ns)


def ego_from_msg(msg: PointCloud2) -> tuple[EgoState, int, int, int]:
    """(EgoState, step, episode, stamp ns)."""
    rows = cloud_to_table(msg, EGO_DTYPE, "ego state")
    if rows.shape[0] != 1:
        raise InputError(f"ego state: {rows.shape[0]} rows, expected 1")
    r = rows[0]
    ego = EgoState(float(r["x"]), float(r["y"]), float(r["yaw"]), float(r["speed"]),
                   float(r["vx"]), float(r["vy"]), float(r["steer"]), float(r["throttle"]),
                   float(r["brake"]), float(r["length"]), float(r["width"]))
    return ego, int(r["step"]), int(r["episode"]), stamp_ns(msg.header.stamp)


def odometry_msg(ego: EgoState, ns: int) -> Odometry:
    msg = Odometry(header=header(ns, FRAME_MAP), child_frame_id=FRAME_EGO)
    p = msg.pose.pose
    p.position.x, p.position.y = float(ego.x), float(ego.y)
    p.orientation.z, p.orientation.w = math.sin(ego.yaw / 2), math.cos(ego.yaw / 2)
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = float(ego.vx), float(ego.vy)
    return msg


def clock_msg(ns: int) -> Clock:
    return Clock(clock=stamp_msg(ns))


# ----------------------------------------------------------------------------- objects
def _ids_u32(ids: np.ndarray, what: str) -> np.ndarray:
    if len(ids) and (ids.min() < 0 or ids.max() >= 2 ** 32):
        raise InputError(f"{what}: track ids must fit in uint32")
    return ids.astype("<u4")


def objects_to_msg(vehicles: AgentArray, pedestrians: AgentArray, ns: int) -> PointCloud2:
    rows = np.zeros(len(vehicles) + len(pedestrians), OBJECT_DTYPE)
    nv = len(vehicles)
    for part, sl, cls in ((vehicles, slice(0, nv), VEHICLE),
                          (pedestrians, slice(nv, None), PEDESTRIAN)):
        r = rows[sl]
        r["x"], r["y"] = part.xy[:, 0], part.xy[:, 1]
        for k in ("yaw", "speed", "length", "width"):
            r[k] = getattr(part, k)
        r["id"] = _ids_u32(part.ids, "objects")
        r["class"] = cls
    return table_to_cloud(rows, ns)


def _agents(rows: np.ndarray) -> AgentArray:
    return AgentArray(rows["id"].astype(np.int64), np.stack([rows["x"], rows["y"]], axis=1),
                      rows["yaw"].astype(np.float64), rows["speed"].astype(np.float64),
                      rows["length"].astype(np.float64), rows["width"].astype(np.float64))


def objects_from_msg(msg: PointCloud2) -> tuple[AgentArray, AgentArray, int]:
    """(vehicles, pedestrians, stamp ns)."""
    rows = cloud_to_table(msg, OBJECT_DTYPE, "objects")
    cls = rows["class"]
    bad = ~np.isin(cls, list(CLASS_NAMES))
    if bad.any():
        raise InputError(f"objects: unknown object class {int(cls[bad][0])} (known: "
                         f"{', '.join(f'{k} {v}' for k, v in CLASS_NAMES.items())})")
    out = []
    for c in (VEHICLE, PEDESTRIAN):
        part = rows[cls == c]
        if len(np.unique(part["id"])) != len(part):
            raise InputError(f"objects: duplicate {CLASS_NAMES[c]} ids")
        out.append(_agents(part))
    return out[0], out[1], stamp_ns(msg.header.stamp)


# ----------------------------------------------------------------------------- predictions
def predictions_to_msg(pred: PredictedTrajectories, ns: int) -> PointCloud2:
    """Long table: per agent, mode 0 = the most likely trajectory (``xy``, ``sigma``) with step 0
    = its position at the prediction time (``origin_xy``, sigma 0), then modes 1..M (``mode_xy``,
    ``mode_sigma``, ``confidence`` = ``mode_prob``) when the predictor gave them all."""
    n, t = len(pred), pred.horizon
    origin = pred.origin_xy if pred.origin_xy is not None else np.full((n, 2), np.nan)
    has_modes = (pred.mode_xy is not None and pred.mode_sigma is not None
                 and pred.mode_prob is not None)
    m = pred.mode_xy.shape[1] if has_modes else 0
    if t + 1 > 255 or m + 1 > 255:
        raise InputError(f"predictions: {t} steps x {m} modes do not fit the table's uint8 fields")
    rows = np.zeros((n, 1 + m, t + 1), PREDICTION_DTYPE)
    rows["id"] = _ids_u32(pred.ids, "predictions")[:, None, None]
    rows["class"] = np.asarray(pred.agent_class)[:, None, None]
    rows["mode"] = np.arange(1 + m)[None, :, None]
    rows["step"] = np.arange(t + 1)[None, None, :]
    rows["t"] = (np.arange(t + 1) * pred.dt).astype(np.float32)[None, None, :]
    xy = np.concatenate([origin[:, None, :], pred.xy], axis=1)  # (N, T+1, 2)
    rows["x"][:, 0], rows["y"][:, 0] = xy[..., 0], xy[..., 1]
    rows["sigma"][:, 0, 1:] = pred.sigma
    rows["confidence"][:, 0] = 1.0
    if m:
        rows["x"][:, 1:, 0] = origin[:, None, 0]
        rows["y"][:, 1:, 0] = origin[:, None, 1]
        rows["x"][:, 1:, 1:] = pred.mode_xy[..., 0]
        rows["y"][:, 1:, 1:] = pred.mode_xy[..., 1]
        rows["sigma"][:, 1:, 1:] = pred.mode_sigma
        rows["confidence"][:, 1:] = pred.mode_prob[:, :, None]
    return table_to_cloud(rows.reshape(-1), ns)


def predictions_from_msg(msg: PointCloud2, dt: float = 0.4
                         ) -> tuple[PredictedTrajectories, int]:
    """(PredictedTrajectories with origin_xy, stamp ns) of a table written by
    :func:`predictions_to_msg`."""
    rows = cloud_to_table(msg, PREDICTION_DTYPE, "predictions")
    ns = stamp_ns(msg.header.stamp)
    if rows.shape[0] == 0:
        empty = PredictedTrajectories.empty(7, dt)
        empty.origin_xy = np.zeros((0, 2))
        return empty, ns
    t = int(rows["step"].max())
    m = int(rows["mode"].max())
    per_agent = (m + 1) * (t + 1)
    if t < 1 or rows.shape[0] % per_agent:
        raise InputError(f"predictions: {rows.shape[0]} rows are not agents x {m + 1} modes x "
                         f"{t + 1} steps")
    grid = rows.reshape(-1, m + 1, t + 1)
    if (np.any(grid["mode"] != np.arange(m + 1)[None, :, None])
            or np.any(grid["step"] != np.arange(t + 1)[None, None, :])
            or np.any(grid["id"] != grid["id"][:, :1, :1])):
        raise InputError("predictions: rows are not ordered agent, mode, step")
    cls = grid["class"][:, 0, 0]
    bad = ~np.isin(cls, list(CLASS_NAMES))
    if bad.any():
        raise InputError(f"predictions: unknown object class {int(cls[bad][0])}")
    if np.any(grid["sigma"] < 0):
        raise InputError("predictions: negative sigma")
    got_dt = float(grid["t"][0, 0, 1])
    if abs(got_dt - dt) > 1e-6:
        raise InputError(f"predictions: step spacing {got_dt:g} s, expected {dt:g} s")
    xy = np.stack([grid["x"], grid["y"]], axis=-1)  # (N, M+1, T+1, 2)
    pred = PredictedTrajectories(grid["id"][:, 0, 0].astype(np.int64), cls.astype(np.uint8),
                                 np.ascontiguousarray(xy[:, 0, 1:]),
                                 np.ascontiguousarray(grid["sigma"][:, 0, 1:]), dt,
                                 origin_xy=np.ascontiguousarray(xy[:, 0, 0]))
    if m:
        pred.mode_xy = np.ascontiguousarray(xy[:, 1:, 1:])
        pred.mode_sigma = np.ascontiguousarray(grid["sigma"][:, 1:, 1:])
        pred.mode_prob = np.ascontiguousarray(grid["confidence"][:, 1:, 0])
    return pred, ns


# ----------------------------------------------------------------------------- layers
def layers_to_image(layers: np.ndarray, ns: int) -> Image:
    """(C, H, W) uint8 -> Image ``8UC<C>``, channels last."""
    c, h, w = layers.shape
    msg = Image(header=header(ns, FRAME_BEV), height=h, width=w, encoding=f"8UC{c}",
                is_bigendian=0, step=w * c)
    # one interleaving copy (cv2.merge, network_layout) and one into the message's array:
    # 0.7 ms for the 15 layers against 2.3 ms for numpy's transposed copy + tobytes
    data = array.array("B")
    data.frombytes(network_layout(layers))
    msg.data = data
    return msg


def layers_from_image(msg: Image, channels: int, height: int, width: int, what: str
                      ) -> tuple[np.ndarray, int]:
    """(C, H, W) uint8 (a view, channels-first strides) and the stamp; validated."""
    _check_frame(msg, FRAME_BEV, what)
    if msg.encoding != f"8UC{channels}" or msg.height != height or msg.width != width:
        raise InputError(f"{what}: {msg.encoding} {msg.height}x{msg.width}, expected "
                         f"8UC{channels} {height}x{width}")
    if msg.step != width * channels or len(msg.data) != height * width * channels:
        raise InputError(f"{what}: {len(msg.data)} bytes with step {msg.step}, expected "
                         f"{height * width * channels} with step {width * channels}")
    hwc = np.frombuffer(msg.data, np.uint8).reshape(height, width, channels)
    return hwc.transpose(2, 0, 1), stamp_ns(msg.header.stamp)


def rgb_image(img: np.ndarray, ns: int) -> Image:
    """(H, W, 3) float in [0, 1] -> rgb8 Image."""
    h, w = img.shape[:2]
    msg = Image(header=header(ns, FRAME_BEV), height=h, width=w, encoding="rgb8",
                is_bigendian=0, step=w * 3)
    msg.data = array.array("B", np.clip(img * 255.0 + 0.5, 0, 255).astype(np.uint8).tobytes())
    return msg


def occupancy_msg(layers: np.ndarray, crop_to_world: np.ndarray, ppm: float, ns: int
                  ) -> OccupancyGrid:
    """Max over ``layers`` (C, H, W) as a 0..100 grid placed on the map under the crop."""
    c, h, w = layers.shape
    occ = (layers.max(axis=0).astype(np.uint16) * 100 + 127) // 255 if c else np.zeros((h, w))
    grid = OccupancyGrid(header=header(ns, FRAME_MAP))
    grid.info.resolution = float(1.0 / ppm)
    grid.info.width, grid.info.height = w, h
    # grid x = +col (the ego's right), grid y = -row (forward): rows flipped, right-handed
    corner = crop_to_world @ np.array([-0.5, h - 0.5, 1.0])
    ex = crop_to_world[:, 0]
    yaw = math.atan2(ex[1], ex[0])
    grid.info.origin = Pose()
    grid.info.origin.position.x, grid.info.origin.position.y = float(corner[0]), float(corner[1])
    grid.info.origin.orientation.z, grid.info.origin.orientation.w = (math.sin(yaw / 2),
                                                                      math.cos(yaw / 2))
    grid.data = array.array("b", np.ascontiguousarray(occ[::-1]).astype(np.int8).tobytes())
    return grid


# ----------------------------------------------------------------------------- command


def command_to_msg(action: np.ndarray, ns: int) -> Vector3Stamped:
    msg = Vector3Stamped(header=header(ns, FRAME_EGO))
    msg.vector.x, msg.vector.y = float(action[0]), float(action[1])
    return msg


def command_from_msg(msg: Vector3Stamped) -> tuple[np.ndarray, int]:
    """([acc, steer] float64, stamp ns); values must be finite and within [-1, 1]."""
    _check_frame(msg, FRAME_EGO, "command")
    a = np.array([msg.vector.x, msg.vector.y], np.float64)
    if not np.isfinite(a).all() or np.any(np.abs(a) > 1.0):
        raise InputError(f"command: [acc, steer] = {a.tolist()} must be finite and in [-1, 1]")
    return a, stamp_ns(msg.header.stamp)


# ----------------------------------------------------------------------------- map, route
def route_msg(route_xy: np.ndarray, ns: int) -> Path:
    msg = Path(header=header(ns, FRAME_MAP))
    xy = np.asarray(route_xy, float).reshape(-1, 2)
    d = np.diff(xy, axis=0, append=xy[-1:] + (xy[-1:] - xy[-2:-1] if len(xy) > 1 else 0.0))
    for (x, y), (dx, dy) in zip(xy, d):
        yaw = math.atan2(dy, dx)
        pose = PoseStamped(header=msg.header)
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.z, pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        msg.poses.append(pose)
    return msg


def route_from_msg(msg: Path) -> np.ndarray:
    _check_frame(msg, FRAME_MAP, "route")
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)
    if not np.isfinite(xy).all():
        raise InputError("route: non-finite positions")
    return xy


def stop_lines_to_msg(lights: StopLines, stop_signs: StopLines, ns: int) -> PointCloud2:
    rows = np.zeros(len(lights) + len(stop_signs), STOP_LINE_DTYPE)
    seg = np.concatenate([lights.segments, stop_signs.segments]).reshape(-1, 2, 2)
    rows["x0"], rows["y0"], rows["x1"], rows["y1"] = (seg[:, 0, 0], seg[:, 0, 1], seg[:, 1, 0],
                                                      seg[:, 1, 1])
    rows["x"], rows["y"] = seg[:, :, 0].mean(axis=1), seg[:, :, 1].mean(axis=1)
    rows["state"] = np.concatenate([lights.state, stop_signs.state]).astype(np.uint8)
    rows["kind"][len(lights):] = STOP_SIGN_LINE
    return table_to_cloud(rows, ns)


def stop_lines_from_msg(msg: PointCloud2) -> tuple[StopLines, StopLines, int]:
    rows = cloud_to_table(msg, STOP_LINE_DTYPE, "stop lines")
    if np.any(rows["state"] > 2) or np.any(rows["kind"] > 1):
        raise InputError("stop lines: unknown state or kind")
    seg = np.stack([np.stack([rows["x0"], rows["y0"]], 1), np.stack([rows["x1"], rows["y1"]], 1)],
                   axis=1)
    light = rows["kind"] == LIGHT_LINE
    return (StopLines(seg[light], rows["state"][light].astype(np.int8)),
            StopLines(seg[~light], rows["state"][~light].astype(np.int8)),
            stamp_ns(msg.header.stamp))


def world_state_from_msgs(ego_msg: PointCloud2, objects_msg: PointCloud2,
                          stop_lines: PointCloud2, route: Path, town: str = "") -> WorldState:
    """The WorldState of one step rebuilt from the bridge's messages: everything the
    observation is drawn from (a bag replay or a node downstream gets the same O_c and O_p)."""
    ego, _, _, ns = ego_from_msg(ego_msg)
    vehicles, pedestrians, ns_o = objects_from_msg(objects_msg)
    lights, stops, ns_l = stop_lines_from_msg(stop_lines)
    if not ns == ns_o == ns_l:
        raise InputError(f"world state: stamps {ns}, {ns_o}, {ns_l} of one step differ")
    return WorldState(ns / 1e9, town, ego, vehicles, pedestrians, lights, stops,
                      route_from_msg(route))


# ----------------------------------------------------------------------------- diagnostics
LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN,
          "error": DiagnosticStatus.ERROR, "stale": DiagnosticStatus.STALE}


def diagnostic_msg(node: str, level: str, message: str, ns: int,
                   values: dict | None = None) -> DiagnosticArray:
    st = DiagnosticStatus(level=LEVELS[level], name=f"gp3/{node}", message=message,
                          hardware_id="gp3_ros")
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    return DiagnosticArray(header=header(ns, ""), status=[st])


def route_metrics_msg(record_dict: dict, metrics: dict, ns: int) -> DiagnosticArray:
    """One finished route: its metrics as key-values plus the full record as JSON."""
    values = {k: metrics[k] for k in metrics}
    values["record_json"] = json.dumps(record_dict, sort_keys=True)
    return diagnostic_msg("sim_bridge_node/route", "ok",
                          f"route ended: {record_dict.get('end_reason', '')}", ns, values)


def route_record_from_msg(msg: DiagnosticArray) -> dict:
    for st in msg.status:
        for kv in st.values:
            if kv.key == "record_json":
                return json.loads(kv.value)
    raise InputError("route metrics: no record_json value")


# ----------------------------------------------------------------------------- markers
def object_markers(vehicles: AgentArray, pedestrians: AgentArray, ego: EgoState, ns: int
                   ) -> MarkerArray:
    out = MarkerArray()
    out.markers.append(Marker(header=header(ns, FRAME_MAP), ns="objects", id=0,
                              action=Marker.DELETEALL))
    k = 1
    for part, cls, rgb in ((vehicles, "vehicle", (0.3, 0.6, 1.0)),
                           (pedestrians, "pedestrian", (1.0, 0.3, 1.0))):
        for i in range(len(part)):
            out.markers.append(_box(ns, k, part.xy[i, 0], part.xy[i, 1], part.yaw[i],
                                    part.length[i], part.width[i], rgb, cls))
            k += 1
    out.markers.append(_box(ns, k, ego.x, ego.y, ego.yaw, ego.length, ego.width,
                            (0.2, 1.0, 0.3), "ego"))
    return out


def _box(ns, mid, x, y, yaw, length, width, rgb, space) -> Marker:
    m = Marker(header=header(ns, FRAME_MAP), ns=space, id=int(mid), type=Marker.CUBE,
               action=Marker.ADD)
    m.pose.position.x, m.pose.position.y, m.pose.position.z = float(x), float(y), 0.75
    m.pose.orientation.z, m.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    m.scale.x, m.scale.y, m.scale.z = max(float(length), 0.3), max(float(width), 0.3), 1.5
    m.color.r, m.color.g, m.color.b, m.color.a = (*map(float, rgb), 0.8)
    return m


def prediction_markers(pred: PredictedTrajectories, ns: int) -> MarkerArray:
    out = MarkerArray()
    out.markers.append(Marker(header=header(ns, FRAME_MAP), ns="predictions", id=0,
                              action=Marker.DELETEALL))
    origin = pred.origin_xy if pred.origin_xy is not None else pred.xy[:, 0]
    for i in range(len(pred)):
        m = Marker(header=header(ns, FRAME_MAP), ns="predictions", id=i + 1,
                   type=Marker.LINE_STRIP, action=Marker.ADD)
        m.pose.orientation.w = 1.0
        m.scale.x = 0.3
        m.color.r, m.color.g, m.color.b, m.color.a = 1.0, 0.6, 0.1, 0.9
        pts = np.concatenate([origin[i:i + 1], pred.xy[i]])
        m.points = [Point(x=float(x), y=float(y), z=0.2) for x, y in pts]
        out.markers.append(m)
    return out
