"""A recording as a video a person watches (``gp3 bag render``), from the recording alone.

One frame per recorded step (``/gp3/bev/context_past``, 10 Hz): the BEV colour composite of the
observation the planner drove from (O_c + O_p with the step's O_f, drawn by
:func:`gp3_ros.observation.render.composite`, as the planner's ``/gp3/viz/bev``), the newest
predicted paths and the mission route drawn over it in the crop's pixels (from the step's ego
state), and a panel with sim time, the command (acc, steer), the speed, and the infractions and
route ends as the route-metrics messages report them. No SUMO, no model: the channel names and
the crop geometry come from the observation config the stack ran with (``observation.yaml`` in
its run directory; default config/observation.yaml), checked against the recorded layers.
Messages are decoded by rosbags from the schemas stored in the recording.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import atomic_path, write_atomic
from gp3_ros.recording.info import bag_info, recording_files

CONTEXT = "/gp3/bev/context_past"
FUTURE = "/gp3/bev/future"
EGO = "/gp3/ego/state"
PREDICTIONS = "/gp3/prediction/trajectories"
ROUTE = "/gp3/mission/route"
COMMAND = "/gp3/control/command"
ROUTE_METRICS = "/gp3/metrics/routes"
#: how long an infraction / route-end banner stays on screen (s of sim time)
BANNER_S = 3.0
PANEL_PX = 96


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _table(msg, dtype: np.dtype) -> np.ndarray:
    data = np.asarray(msg.data, np.uint8)
    if msg.point_step != dtype.itemsize or len(data) % dtype.itemsize:
        raise InputError(f"a {len(data)}-byte table with point_step {msg.point_step} is not "
                         f"the contract's {dtype.itemsize}-byte rows")
    return np.frombuffer(data.tobytes(), dtype)


def _layers(msg, channels: int, what: str) -> np.ndarray:
    if msg.encoding != f"8UC{channels}":
        raise InputError(f"{what}: recorded {msg.encoding} layers, the observation config "
                         f"makes 8UC{channels} (pass the run's --observation-config)")
    hwc = np.asarray(msg.data, np.uint8).reshape(msg.height, msg.width, channels)
    return hwc.transpose(2, 0, 1)


def check_output(path: Path, what: str) -> None:
    """A one-line error now, not after minutes of rendering, when ``path`` cannot be written."""
    parent = path.parent if str(path.parent) else Path(".")
    probe = parent
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{what} {path}: {probe} is not a writable directory")
    if path.is_dir():
        raise InputError(f"{what} {path}: is a directory")


class _Renderer:
    def __init__(self, observation_config, scale: int):
        # cv2, networkx, gymnasium: loaded on first use, not when this module is imported
        import cv2

        from gp3_ros.nodes.messages import EGO_DTYPE, PREDICTION_DTYPE
        from gp3_ros.observation.bev import BevGeometry
        from gp3_ros.observation.builder import channel_table_of

        self.cv2 = cv2
        self.ego_dtype, self.pred_dtype = EGO_DTYPE, PREDICTION_DTYPE
        table = channel_table_of(observation_config)
        self.channels = [r[0] for r in table]
        self.n_future = sum(1 for r in table if r[1] == "O_f")
        self.n_context = len(self.channels) - self.n_future
        self.geom = BevGeometry(observation_config.bev)
        p = observation_config.past
        self.light_values = {"green": p.green_value, "yellow": p.yellow_value,
                             "red": p.red_value}
        if not p.stop_signs_channel:
            self.light_values["stop_sign"] = p.stop_sign_value
        self.scale = int(scale)

    def frame(self, ctx: np.ndarray, fut: np.ndarray | None, ego: np.ndarray | None,
              preds: np.ndarray | None, route_xy: np.ndarray | None, command, sim_s: float,
              banners: list[str]) -> np.ndarray:
        # networkx, gymnasium (via gp3_ros.observation): loaded on first use, not at import
        from gp3_ros.observation.render import composite

        cv2, s = self.cv2, self.scale
        if fut is None:
            fut = np.zeros((self.n_future,) + ctx.shape[1:], np.uint8)
        bev = np.concatenate([ctx, fut], axis=0)
        rgb = composite(bev, self.channels, self.geom, self.light_values)
        img = cv2.cvtColor(np.clip(rgb * 255 + 0.5, 0, 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
        h, w = img.shape[:2]
        img = cv2.resize(img, (w * s, h * s), interpolation=cv2.INTER_NEAREST)
        if ego is not None:
            m = self.geom.world_to_crop(float(ego["x"]), float(ego["y"]), float(ego["yaw"]))
            if route_xy is not None and len(route_xy) > 1:
                px = self.geom.apply(m, route_xy) * s
                cv2.polylines(img, [np.rint(px).astype(np.int32)], False, (235, 160, 60), 1,
                              cv2.LINE_AA)
            if preds is not None and len(preds):
                main = preds[preds["mode"] == 0]
                for agent in np.unique(main["id"]):
                    rows = main[main["id"] == agent]
                    rows = rows[np.argsort(rows["step"])]
                    xy = np.stack([rows["x"], rows["y"]], axis=1)
                    xy = xy[np.isfinite(xy).all(axis=1)]
                    if len(xy) < 2:
                        continue
                    px = self.geom.apply(m, xy) * s
                    colour = (80, 220, 255) if int(rows["class"][0]) == 0 else (255, 120, 255)
                    cv2.polylines(img, [np.rint(px).astype(np.int32)], False, colour, 2,
                                  cv2.LINE_AA)
                    cv2.circle(img, tuple(np.rint(px[-1]).astype(int)), 3, colour, -1)
        panel = np.zeros((PANEL_PX, img.shape[1], 3), np.uint8)
        speed = f"{float(ego['speed']):5.2f} m/s" if ego is not None else "  -  "
        if command is not None:
            acc, steer = command
            cmd = (f"acc {acc:+.2f} ({'throttle' if acc > 0 else 'brake'})  "
                   f"steer {steer:+.2f}")
        else:
            cmd = "no command yet"
        lines = [(f"sim {sim_s:8.1f} s   speed {speed}", (230, 230, 230)),
                 (cmd, (230, 230, 230))]
        lines += [(b, (60, 60, 255)) for b in banners[-2:]]
        for i, (text, colour) in enumerate(lines):
            cv2.putText(panel, text, (8, 20 + 22 * i), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1,
                        cv2.LINE_AA)
        if command is not None:  # bars: acc (green/red) and steer (centre = straight)
            x0, bw = panel.shape[1] - 130, 110
            acc, steer = command
            cv2.rectangle(panel, (x0, 10), (x0 + bw, 24), (90, 90, 90), 1)
            mid = x0 + bw // 2
            cv2.rectangle(panel, (mid, 11), (int(mid + acc * bw / 2), 23),
                          (60, 200, 60) if acc > 0 else (60, 60, 230), -1)
            cv2.rectangle(panel, (x0, 32), (x0 + bw, 46), (90, 90, 90), 1)
            cv2.line(panel, (int(mid + steer * bw / 2), 32), (int(mid + steer * bw / 2), 46),
                     (240, 240, 240), 3)
        return np.concatenate([img, panel], axis=0)


def render_recording(path: str | Path, out: str | Path | None = None,
                     frames_dir: str | Path | None = None, *, start_s: float = 0.0,
                     end_s: float | None = None, every: int = 1, observation_config=None,
                     scale: int = 3, fps: float = 10.0, on_frame=None) -> dict:
    """Write the video ``out`` (mp4) and/or PNG frames under ``frames_dir``; returns
    ``{"frames", "out", "frames_dir", "width", "height", "start_s", "end_s"}``. ``start_s`` /
    ``end_s``: seconds from the recording's first message; ``every``: keep every N-th step."""
    # cv2, networkx, gymnasium: loaded on first use, not when this module is imported
    import cv2
    from rosbags.highlevel import AnyReader

    from gp3_ros.observation.builder import load_observation_config

    path = Path(path)
    if out is None and frames_dir is None:
        raise InputError("nothing to write: give --out and/or --frames")
    if every < 1:
        raise InputError(f"every = {every} must be >= 1")
    if out is not None:
        out = Path(out)
        if out.suffix.lower() != ".mp4":
            raise InputError(f"--out {out}: the video must end in .mp4")
        check_output(out, "--out")
    if frames_dir is not None:
        frames_dir = Path(frames_dir)
        check_output(frames_dir / "frame.png", "--frames")
    info = bag_info(path)  # every file checked: foreign / truncated files are one-line errors
    present = {t["name"]: t["count"] for t in info["topics"]}
    if not present.get(CONTEXT):
        raise InputError(f"{path}: topic {CONTEXT} is not in the recording (the video is drawn "
                         "from the BEV layers: record it)")
    cfg = (observation_config if observation_config is not None and not isinstance(
        observation_config, (str, Path)) else load_observation_config(observation_config))
    r = _Renderer(cfg, scale)
    t0 = info["start_ns"]
    lo_ns = t0 + int(start_s * 1e9)
    hi_ns = t0 + int(end_s * 1e9) if end_s is not None else None
    files = recording_files(path)
    wanted = {CONTEXT, FUTURE, EGO, PREDICTIONS, ROUTE, COMMAND, ROUTE_METRICS}
    futures: dict[int, np.ndarray] = {}
    egos: dict[int, np.ndarray] = {}
    commands: dict[int, tuple[float, float]] = {}
    state = {"preds": None, "route": None, "command": None, "banners": []}
    pending: list = []  # the step waiting for its O_f / command (they arrive after its layers)
    written = {"n": 0, "seen": 0}
    writer = {"v": None, "tmp": None}  # the video, written to the temp path of atomic_path
    size = {}

    def emit(stamp: int, ctx: np.ndarray) -> None:
        written["seen"] += 1
        if (written["seen"] - 1) % every:
            return
        sim_s = stamp / 1e9
        cmd = commands.get(stamp, state["command"])
        banners = [text for t, text in state["banners"] if sim_s - BANNER_S <= t <= sim_s + 0.05]
        img = r.frame(ctx, futures.get(stamp), egos.get(stamp), state["preds"], state["route"],
                      cmd, sim_s, banners)
        size["h"], size["w"] = img.shape[:2]
        if out is not None:
            if writer["v"] is None:
                writer["v"] = cv2.VideoWriter(str(writer["tmp"]), cv2.VideoWriter_fourcc(*"mp4v"),
                                              max(1.0, fps / every), (img.shape[1], img.shape[0]))
                if not writer["v"].isOpened():
                    raise InputError(f"--out {out}: OpenCV cannot write an mp4 video here")
            writer["v"].write(img)
        if frames_dir is not None:
            ok, png = cv2.imencode(".png", img)
            write_atomic(frames_dir / f"frame_{written['n']:06d}.png", png.tobytes())
        written["n"] += 1
        if on_frame is not None:
            on_frame(written["n"])

    with contextlib.ExitStack() as stack:
        if out is not None:  # the video appears complete, or not at all
            writer["tmp"] = stack.enter_context(atomic_path(out))
            stack.callback(lambda: writer["v"] is not None and writer["v"].release())
        with AnyReader(files) as reader:
            conns = [c for c in reader.connections if c.topic in wanted]
            for conn, log_ns, raw in reader.messages(connections=conns):
                if hi_ns is not None and log_ns > hi_ns:
                    break
                topic = conn.topic
                msg = reader.deserialize(raw, conn.msgtype)
                if topic == CONTEXT:
                    if pending:
                        emit(*pending.pop())
                    if log_ns >= lo_ns:
                        pending.append((_stamp(msg), np.array(_layers(msg, r.n_context,
                                                                      CONTEXT))))
                    for d in (futures, egos, commands):  # keep a few steps only
                        for k in sorted(d)[:-8]:
                            del d[k]
                elif topic == FUTURE:
                    futures[_stamp(msg)] = np.array(_layers(msg, r.n_future, FUTURE))
                elif topic == EGO:
                    rows = _table(msg, r.ego_dtype)
                    if len(rows):
                        egos[_stamp(msg)] = rows[0]
                elif topic == PREDICTIONS:
                    state["preds"] = _table(msg, r.pred_dtype)
                elif topic == ROUTE:
                    state["route"] = np.array([[p.pose.position.x, p.pose.position.y]
                                               for p in msg.poses], float)
                elif topic == COMMAND:
                    commands[_stamp(msg)] = (float(msg.vector.x), float(msg.vector.y))
                    state["command"] = commands[_stamp(msg)]
                elif topic == ROUTE_METRICS:
                    _route_banners(msg, state["banners"], _stamp(msg) / 1e9)
            if pending:
                emit(*pending.pop())
        if written["n"] == 0:
            raise InputError(f"{path}: no recorded step between {start_s} s and "
                             f"{end_s if end_s is not None else 'the end'} (the recording spans "
                             f"{info['duration_s']} s)")  # and no empty video left
    return {"frames": written["n"], "out": str(out) if out is not None else None,
            "frames_dir": str(frames_dir) if frames_dir is not None else None,
            "width": size.get("w", 0), "height": size.get("h", 0), "start_s": start_s,
            "end_s": end_s, "every": every, "fps": max(1.0, fps / every)}


def _route_banners(msg, banners: list, sim_s: float) -> None:
    """Infractions and the route's end from a route-metrics message (sent as the route ends)."""
    for st in msg.status:
        for kv in st.values:
            if kv.key != "record_json":
                continue
            try:
                rec = json.loads(kv.value)
            except ValueError:
                continue
            for inf in rec.get("infractions", []):  # each one ends its route: shown there
                kind = inf.get("kind", "?") if isinstance(inf, dict) else str(inf)
                banners.append((sim_s, f"INFRACTION {kind}"))
            banners.append((sim_s, f"route ended: {rec.get('end_reason', '?')} "
                                   f"({100 * float(rec.get('completion', 0)):.0f} % done)"))
