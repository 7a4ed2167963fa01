"""The MCAP writer: rosbag2's layout, read back by independent readers, valid after every flush."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image, PointCloud2

from gp3_ros.core.errors import InputError
from gp3_ros.recording import McapBagWriter, message_definition, qos_yaml, type_hash
from ros_helpers import read_bag


def image(i: int) -> bytes:
    m = Image(height=2, width=3, encoding="8UC1", step=3, data=bytes(range(i, i + 6)))
    m.header.stamp.sec = i
    return serialize_message(m)


def test_schema_is_the_msg_text_with_every_dependency_once():
    text = message_definition("sensor_msgs/msg/PointCloud2")
    blocks = text.split("=" * 80 + "\n")
    names = [b.splitlines()[0] for b in blocks[1:]]
    assert names == ["MSG: sensor_msgs/PointField", "MSG: std_msgs/Header",
                     "MSG: builtin_interfaces/Time"]
    assert "PointField[] fields" in blocks[0] and "uint32 nanosec" in blocks[3]
    assert type_hash("sensor_msgs/msg/PointCloud2").startswith("RIHS01_")
    with pytest.raises(InputError, match="no_such_msgs"):
        message_definition("no_such_msgs/msg/Thing")


def test_a_closed_file_reads_back_in_rosbags_and_mcap(tmp_path):
    path = tmp_path / "bag.mcap"
    with McapBagWriter(path, chunk_size=2000) as w:
        w.add_topic("/img", "sensor_msgs/msg/Image", qos_yaml(durability="transient_local"))
        w.add_topic("/cloud", "sensor_msgs/msg/PointCloud2")
        for i in range(50):
            w.write("/img", image(i), 1_000 + i, 900 + i)
            if i % 5 == 0:
                w.write("/cloud", serialize_message(PointCloud2()), 1_000 + i)
    bag = read_bag(path)
    assert [m.data.tolist()[0] for _, m in bag["/img"]] == list(range(50))
    assert len(bag["/cloud"]) == 10 and [t for t, _ in bag["/img"]][:2] == [1000, 1001]
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert reader.get_header().profile == "ros2"
        assert summary.statistics.message_count == 60 and len(summary.chunk_indexes) > 1
        ch = {c.topic: c for c in summary.channels.values()}
        assert ch["/img"].message_encoding == "cdr"
        assert summary.schemas[ch["/img"].schema_id].encoding == "ros2msg"
        qos = yaml.safe_load(ch["/img"].metadata["offered_qos_profiles"])
        assert qos[0]["durability"] == "transient_local" and qos[0]["reliability"] == "reliable"
        assert ch["/img"].metadata["topic_type_hash"] == type_hash("sensor_msgs/msg/Image")
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        info = yaml.safe_load(meta["rosbag2"]["serialized_metadata"])["rosbag2_bagfile_information"]
        assert info["message_count"] == 60 and info["storage_identifier"] == "mcap"
        msgs = list(reader.iter_messages())
        assert [m.publish_time for _, c, m in msgs if c.topic == "/img"][:2] == [900, 901]


def test_a_writer_killed_with_sigkill_leaves_everything_up_to_the_last_flush(tmp_path):
    path = tmp_path / "killed.mcap"
    script = textwrap.dedent(f"""
        import sys, time
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import Image
        from gp3_ros.recording import McapBagWriter
        w = McapBagWriter({str(path)!r}, flush_interval_s=3600)
        w.add_topic("/img", "sensor_msgs/msg/Image")
        for i in range(30):
            w.write("/img", serialize_message(Image(width=i)), i)
            if i == 19:
                w.flush()
                print("flushed", flush=True)
        time.sleep(600)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "flushed"
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    bag = read_bag(path)  # rosbags refuses a file without a valid footer: this one has one
    assert [m.width for _, m in bag["/img"]] == list(range(20))


def test_bad_use_is_a_one_line_error(tmp_path):
    with pytest.raises(InputError, match="must end in .mcap"):
        McapBagWriter(tmp_path / "x.bag")
    w = McapBagWriter(tmp_path / "x.mcap")
    with pytest.raises(InputError, match="not added"):
        w.write("/nope", b"", 0)
    with pytest.raises(InputError, match="reliability"):
        qos_yaml(reliability="sometimes")
    w.close()
    assert read_bag(Path(tmp_path / "x.mcap")) == {}
