"""recorder_node as a process: Ctrl-C during heavy traffic closes the file whole, and a recorder
started again after a SIGKILL (a respawn) continues into a new file and records the gap."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from gp3_ros.recording import read_state
from gp3_ros.recording.info import bag_info
from ros_helpers import ros_env

HERE = Path(__file__).resolve().parent

PUBLISHER = textwrap.dedent("""
    import array, sys, time
    import rclpy
    from rclpy.qos import QoSProfile
    from sensor_msgs.msg import Image
    from geometry_msgs.msg import Vector3Stamped
    rclpy.init()
    node = rclpy.create_node("heavy_traffic")
    img = node.create_publisher(Image, "/gp3/viz/bev", QoSProfile(depth=10))
    cmd = node.create_publisher(Vector3Stamped, "/gp3/control/command", QoSProfile(depth=10))
    while img.get_subscription_count() < 1 or cmd.get_subscription_count() < 1:
        time.sleep(0.02)
    data = array.array("B", bytes(192 * 192 * 3))
    i = 0
    while True:
        m = Image(height=192, width=192, encoding="rgb8", step=576, data=data)
        m.header.stamp.sec = i
        m.header.frame_id = "gp3_bev"
        img.publish(m)
        c = Vector3Stamped()
        c.header.stamp.sec = i
        c.header.frame_id = "base_link"
        cmd.publish(c)
        i += 1
        time.sleep(0.004)
""")


def start_recorder(output: Path, env: dict, log: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "gp3_ros.nodes.recorder", "--ros-args",
           "-p", f"output:={output}", "-p", "flush_interval_s:=0.05",
           "-p", "topics:=['/gp3/viz/bev', '/gp3/control/command']"]
    return subprocess.Popen(cmd, env=env, stdout=open(log, "a"), stderr=subprocess.STDOUT,
                            start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def flushed(path: Path) -> int:
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary().statistics.message_count
    except Exception:  # not there yet, or rewritten while read
        return 0


def wait_for(cond, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def stamps(path: Path) -> dict[str, list[int]]:
    """topic -> header stamps, by rosbags and by mcap with CRCs (they must agree)."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        a: dict[str, list[int]] = {}
        for conn, _, raw in reader.messages():
            a.setdefault(conn.topic, []).append(
                reader.deserialize(raw, conn.msgtype).header.stamp.sec)
    from mcap_ros2.decoder import DecoderFactory

    b: dict[str, list[int]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _, ch, _, m in reader.iter_decoded_messages(log_time_order=True):
            b.setdefault(ch.topic, []).append(m.header.stamp.sec)
    assert a == b
    return a


@pytest.mark.slow
def test_ctrl_c_during_traffic_closes_whole_and_a_respawn_continues(tmp_path):
    env = ros_env()
    out = tmp_path / "rec.mcap"
    log = tmp_path / "recorder.log"
    pub = subprocess.Popen([sys.executable, "-c", PUBLISHER], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                           start_new_session=True)
    procs = [pub]
    try:
        first = start_recorder(out, env, log)
        procs.append(first)
        wait_for(lambda: flushed(out) > 100)
        first.send_signal(signal.SIGKILL)  # the recorder dies mid-traffic
        first.wait(30)
        kept = stamps(out)  # what the dead recorder flushed is readable
        assert len(kept["/gp3/viz/bev"]) > 10
        second = start_recorder(out, env, log)  # the launcher's respawn: same arguments
        procs.append(second)
        part = tmp_path / "rec_1.mcap"
        wait_for(lambda: flushed(part) > 100)
        second.send_signal(signal.SIGINT)  # Ctrl-C while messages pour in
        assert second.wait(30) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait(10)
    text = log.read_text()
    assert "died: continuing into rec_1.mcap" in text, text[-2000:]
    assert stamps(out) == kept  # the first life's file is untouched
    state = read_state(out)
    assert state["state"] == "closed" and state["files"] == ["rec.mcap", "rec_1.mcap"]
    gap = state["gaps"][0]
    assert gap["end_ns"] > gap["start_ns"] > 0 and gap["duration_s"] > 0
    logged = json.loads(re.findall(r"topic_counts (\{.*\})", text)[-1])
    info = bag_info(out)  # both files of the recording
    assert {t["name"]: t["count"] for t in info["topics"]} == logged == state["topic_counts"]
    assert info["gaps"] == state["gaps"]
    second_life = stamps(tmp_path / "rec_1.mcap")
    assert second_life["/gp3/viz/bev"][0] > kept["/gp3/viz/bev"][-1]
    with open(tmp_path / "rec_1.mcap", "rb") as f:  # closed by the recorder itself
        assert "rosbag2" in {m.name for m in make_reader(f).iter_metadata()}


@pytest.mark.slow
def test_gp3_stack_records_one_route_compressed_and_whole(tmp_path):
    """The whole stack: one route recorded with zstd, closed on the normal stop."""
    rec = tmp_path / "run.mcap"
    p = subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", "stack", "--routes", "1",
                        "--max-steps", "300", "--record", str(rec), "--run-dir",
                        str(tmp_path / "run"), "--json"], env=ros_env(), capture_output=True,
                       text=True, timeout=600, cwd=HERE.parent)
    assert p.returncode in (0, 1), p.stderr[-3000:]
    info = bag_info(rec)
    assert set(info["compression"]) == {"zstd"}
    logged = json.loads(re.findall(r"topic_counts (\{.*\})",
                                   (tmp_path / "run" / "recorder_node.log").read_text())[-1])
    assert {t["name"]: t["count"] for t in info["topics"]} == logged
    assert logged["/gp3/control/command"] > 0 and read_state(rec)["state"] == "closed"


@pytest.mark.slow
def test_a_bad_output_or_topic_is_a_one_line_error(tmp_path):
    (tmp_path / "file").write_text("")
    for args, match in ((["-p", f"output:={tmp_path / 'file' / 'x.mcap'}"], "cannot write"),
                        (["-p", "topics:=['/nope']"], "'/nope' matches no topic")):
        p = subprocess.run([sys.executable, "-m", "gp3_ros.nodes.recorder", "--ros-args"] + args,
                           env=ros_env(), capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and match in p.stderr, p.stderr
        assert len(p.stderr.strip().splitlines()) == 1
