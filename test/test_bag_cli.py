"""``gp3 bag info`` / ``gp3 bag render`` on recordings made here, and the Foxglove layout.

The recordings are written by the recorder's own parts (:class:`BagRecorder`) with messages made
by the nodes' conversions (gp3_ros.nodes.messages), as the stack publishes them: a short drive
of the ego along a straight route with objects, predictions, O_f layers and one route end.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from gp3_ros.core.errors import InputError
from gp3_ros.nodes import contract as C
from gp3_ros.recording import BagRecorder, TopicSpec, qos_yaml, read_state

ROOT = Path(__file__).resolve().parents[1]
GP3 = [sys.executable, "-m", "gp3_ros.cli.main"]
STEPS = 12


def make_recording(out: Path, steps: int = STEPS, topics=None, **options) -> dict[str, int]:
    """A recording of ``steps`` stack steps; returns the topic counts the recorder logged."""
    from gp3_ros.core.state import EgoState
    from gp3_ros.nodes import messages as M
    from gp3_ros.observation.builder import channel_table_of, load_observation_config
    from gp3_ros.prediction.interface import PredictedTrajectories

    cfg = load_observation_config()
    table = channel_table_of(cfg)
    n_fut = sum(1 for r in table if r[1] == "O_f")
    n_ctx = len(table) - n_fut
    h, w = cfg.bev.height_px, cfg.bev.width_px
    chosen = [C.topic(n) for n in (topics or [
        C.CONTEXT_PAST.name, C.FUTURE.name, C.EGO_STATE.name, C.PREDICTIONS.name,
        C.ROUTE.name, C.COMMAND.name, C.ROUTE_METRICS.name, C.CLOCK.name])]
    bag = BagRecorder(out, [TopicSpec(t.name, t.type_name, qos_yaml(t.reliability, t.durability,
                                                                    t.depth)) for t in chosen],
                      **options)
    names = {t.name for t in chosen}
    t0 = 1_700_000_000_000_000_000
    rng = np.random.default_rng(0)

    def put(topic, msg, log_ns):
        if topic in names:
            bag.write(topic, serialize_message(msg), log_ns)

    route = np.stack([np.linspace(0, 60, 30), np.zeros(30)], axis=1)
    put(C.ROUTE.name, M.route_msg(route, 0), t0)
    for k in range(steps):
        ns = int((k + 1) * 1e8)  # sim time of step k
        log = t0 + k * 100_000_000 + 1000
        ego = EgoState(x=2.0 * k * 0.1, y=0.0, yaw=0.0, speed=2.0, vx=2.0, vy=0.0, steer=0.0,
                       throttle=0.5, brake=0.0, length=4.5, width=1.9)
        put(C.CLOCK.name, M.clock_msg(ns), log)
        put(C.EGO_STATE.name, M.ego_to_msg(ego, k, 0, ns), log + 1)
        ctx = np.zeros((n_ctx, h, w), np.uint8)
        ctx[0, :, w // 2 - 12: w // 2 + 12] = 255  # a road up the middle
        ctx[3 + k % 3, 40:60, 80:100] = 255
        put(C.CONTEXT_PAST.name, M.layers_to_image(ctx, ns), log + 2)
        if k % 4 == 0:
            xy = np.stack([10 + np.arange(1, 7) * 1.0, np.full(6, 3.0)], axis=1)[None]
            pred = PredictedTrajectories(np.array([7]), np.array([0], np.uint8), xy,
                                         np.full((1, 6), 0.5), 0.4,
                                         origin_xy=np.array([[10.0, 3.0]]))
            put(C.PREDICTIONS.name, M.predictions_to_msg(pred, ns), log + 3)
        fut = (rng.random((n_fut, h, w)) > 0.995).astype(np.uint8) * 255
        put(C.FUTURE.name, M.layers_to_image(fut, ns), log + 4)
        put(C.COMMAND.name, M.command_to_msg(np.array([0.4, math.sin(k) * 0.3]), ns), log + 5)
    record = {"end_reason": "collision_vehicle", "completion": 0.4,
              "infractions": [{"kind": "collision_vehicle", "time": steps * 0.1}]}
    put(C.ROUTE_METRICS.name, M.route_metrics_msg(record, {"completion": 0.4}, steps * 100_000_000),
        t0 + steps * 100_000_000)
    bag.close()
    return read_state(out)["topic_counts"]


def gp3(*args, check=True) -> subprocess.CompletedProcess:
    p = subprocess.run(GP3 + list(args), capture_output=True, text=True, cwd=ROOT, timeout=300)
    if check:
        assert p.returncode == 0, p.stderr
    return p


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> tuple[Path, dict[str, int]]:
    out = tmp_path_factory.mktemp("bag") / "run.mcap"
    return out, make_recording(out)


def test_bag_info_agrees_with_the_counts_the_recorder_logged(recording):
    path, counts = recording
    info = json.loads(gp3("bag", "info", str(path), "--json").stdout)
    assert {t["name"]: t["count"] for t in info["topics"]} == counts
    assert info["message_count"] == sum(counts.values())
    assert info["compression"] == {"zstd": info["files"][0]["chunks"]}
    by = {t["name"]: t for t in info["topics"]}
    assert by[C.CONTEXT_PAST.name]["type"] == C.CONTEXT_PAST.type_name
    assert by[C.CONTEXT_PAST.name]["rate_hz"] == pytest.approx(10.0, rel=1e-3)
    assert info["duration_s"] == pytest.approx(STEPS * 0.1, abs=0.01)
    text = gp3("bag", "info", str(path)).stdout
    assert "Chunk compression: zstd" in text and f"Count: {counts[C.COMMAND.name]}" in text


def test_bag_info_of_a_split_directory_and_a_continued_file(tmp_path):
    from gp3_ros.recording.info import bag_info

    out = tmp_path / "split"
    counts = make_recording(out, max_bag_size=400_000)
    info = bag_info(out)
    assert len(info["files"]) > 1 and info["kind"] == "directory"
    assert {t["name"]: t["count"] for t in info["topics"]} == counts


def test_bag_info_errors_are_one_line(tmp_path, recording):
    path, _ = recording
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    foreign = tmp_path / "foreign.mcap"
    foreign.write_bytes(b"PK\x03\x04 this is a zip file" * 10)
    from gp3_ros.recording.info import bag_info

    p = gp3("bag", "info", str(cut), check=False)
    assert p.returncode == 2 and "truncated" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    for target, match in ((foreign, "not an MCAP file"), (tmp_path / "missing.mcap",
                                                           "no such file")):
        with pytest.raises(InputError, match=match):
            bag_info(target)


@pytest.mark.slow
def test_render_writes_one_frame_per_step_and_the_frames_are_drawn(tmp_path, recording):
    import cv2

    path, counts = recording
    out = tmp_path / "v" / "run.mp4"
    frames = tmp_path / "frames"
    res = json.loads(gp3("bag", "render", str(path), "--out", str(out), "--frames", str(frames),
                         "--json").stdout)
    assert res["frames"] == counts[C.CONTEXT_PAST.name] == STEPS
    cap = cv2.VideoCapture(str(out))
    n, images = 0, []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        n += 1
        images.append(img)
    assert n == STEPS
    pngs = sorted(frames.glob("frame_*.png"))
    assert len(pngs) == STEPS
    first = cv2.imread(str(pngs[0]))
    assert first.shape[:2] == (res["height"], res["width"])
    assert first.std() > 10  # not blank: road, panel text, the ego
    bev_h = res["height"] - 96
    assert (first[:bev_h, :, 2] > 150).sum() > 50  # the future heat / road are drawn
    last = cv2.imread(str(pngs[-1]))
    panel = last[bev_h:]
    assert (panel[..., 2] > 200).sum() > 30  # the red infraction banner of the route end
    assert not list(out.parent.glob(".*.mp4"))  # no temporary left behind
    # --start / --end / --every select steps
    from gp3_ros.recording.render import render_recording

    res = render_recording(path, frames_dir=tmp_path / "f2", start_s=0.3, end_s=0.95, every=2)
    assert res["frames"] == 4  # steps 3, 5, 7, 9 (0.3 .. 0.9 s after the start)


@pytest.mark.slow
def test_render_errors_are_one_line(tmp_path):
    from gp3_ros.recording.render import render_recording

    only = tmp_path / "cmd.mcap"
    make_recording(only, topics=[C.COMMAND.name])
    with pytest.raises(InputError, match="/gp3/bev/context_past is not in the recording"):
        render_recording(only, tmp_path / "x.mp4")
    full = tmp_path / "full.mcap"
    make_recording(full, steps=2)
    (tmp_path / "file").write_text("")
    p = gp3("bag", "render", str(full), "--out", str(tmp_path / "file" / "x.mp4"), check=False)
    assert p.returncode == 2 and "not a writable directory" in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    with pytest.raises(InputError, match="must end in .mp4"):
        render_recording(full, tmp_path / "x.avi")
    with pytest.raises(InputError, match="no recorded step between 100.0 s"):
        render_recording(full, tmp_path / "late.mp4", start_s=100.0)
    assert not list(tmp_path.glob("*.mp4")) and not list(tmp_path.glob(".*"))  # nothing left


def _field_path_ok(type_name: str, path: str) -> bool:
    """Does ``a.b[0].c`` name a field of ``type_name`` (rclpy's message introspection)?"""
    import importlib
    import re

    pkg, _, name = type_name.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    for part in path.split("."):
        field = re.sub(r"\[\d+\]$", "", part)
        types = cls.get_fields_and_field_types()
        if field not in types:
            return False
        t = types[field]
        t = re.sub(r"^sequence<(.*)>$", r"\1", t).split("[")[0]
        if "/" in t:
            p2, n2 = t.split("/")
            cls = getattr(importlib.import_module(f"{p2}.msg"), n2)
    return True


def test_the_foxglove_layout_names_only_contract_topics_of_the_expected_types():
    layout = json.loads((ROOT / "config" / "foxglove" / "gp3_stack.json").read_text())
    panels = layout["configById"]
    three_d = {"visualization_msgs/msg/MarkerArray", "nav_msgs/msg/OccupancyGrid",
               "nav_msgs/msg/Path", "nav_msgs/msg/Odometry"}
    named = []
    for pid, cfg in panels.items():
        kind = pid.split("!")[0]
        if kind == "Image":
            named.append((cfg["imageMode"]["imageTopic"], {"sensor_msgs/msg/Image"}, None))
        elif kind == "3D":
            named += [(t, three_d, None) for t in cfg["topics"]]
        elif kind == "Plot":
            for p in cfg["paths"]:
                topic, _, field = p["value"].partition(".")
                named.append((topic, None, field))
        elif kind == "DiagnosticSummary":
            named.append((cfg["topicToRender"], {"diagnostic_msgs/msg/DiagnosticArray"}, None))
        elif kind == "RawMessages":
            topic, _, field = cfg["topicPath"].partition(".")
            named.append((topic, None, field))
        else:
            pytest.fail(f"panel {pid}: the test does not know what it shows")
    assert {n for n, _, _ in named} >= {C.VIZ_BEV.name, C.VIZ_OBJECTS.name, C.VIZ_FUTURE.name,
                                        C.VIZ_PREDICTIONS.name, C.COMMAND.name, C.DIAGNOSTICS.name}
    for topic, types, field in named:
        assert topic in C.BY_NAME, f"{topic} is not in the contract"
        t = C.BY_NAME[topic].type_name
        if types is not None:
            assert t in types, f"{topic}: {t}, the panel expects {types}"
        if field:
            assert _field_path_ok(t, field), f"{topic}.{field} is not a field of {t}"

    def leaves(node):
        if isinstance(node, str):
            return [node]
        return leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)
