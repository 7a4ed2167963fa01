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
    # rosbags refuses a file without a valid footer: this one (zstd chunks) has one
    assert three_readers(path) == {"/img": list(range(20))}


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


# --------------------------------------------------------------------------- issue 24
def three_readers(path: Path) -> dict[str, list[int]]:
    """topic -> Image widths, read by rosbags, by mcap (CRCs checked) + mcap_ros2's decoder and
    by rclpy's deserializer; the three must agree."""
    from mcap_ros2.decoder import DecoderFactory
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader

    paths = [path] if path.is_file() else [path]
    with AnyReader(paths) as reader:
        a: dict[str, list[int]] = {}
        for conn, _, raw in reader.messages():
            a.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype).width)
    files = [path] if path.is_file() else sorted(path.glob("*.mcap"),
                                                 key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    b: dict[str, list[int]] = {}
    c: dict[str, list[int]] = {}
    for f in files:
        with open(f, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
                b.setdefault(channel.topic, []).append(decoded.width)
                c.setdefault(channel.topic, []).append(
                    deserialize_message(message.data, Image).width)
    assert a == b == c
    return a


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_compressed_chunks_read_back_in_three_readers(tmp_path, compression):
    path = tmp_path / "c.mcap"
    big = bytes(200_000)  # compresses well: the chunks must be far smaller than the messages
    with McapBagWriter(path, chunk_size=300_000, compression=compression) as w:
        w.add_topic("/img", "sensor_msgs/msg/Image")
        for i in range(20):
            w.write("/img", serialize_message(Image(width=i, data=big)), 1000 + i)
    assert three_readers(path) == {"/img": list(range(20))}
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert {c.compression for c in chunks} == {"" if compression == "none" else compression}
    size = path.stat().st_size
    assert (size < 200_000) if compression != "none" else (size > 20 * 200_000)


def test_a_failed_write_changes_nothing_and_the_next_flush_writes_it(tmp_path, monkeypatch):
    """The writer's state changes only after its write succeeded (issue 24: an interrupted flush
    left a chunk index pointing where close() then put the metadata)."""
    import os as _os

    path = tmp_path / "f.mcap"
    w = McapBagWriter(path, flush_interval_s=3600)
    w.add_topic("/img", "sensor_msgs/msg/Image")
    for i in range(5):
        w.write("/img", serialize_message(Image(width=i)), 100 + i)
    w.flush()
    for i in range(5, 9):
        w.write("/img", serialize_message(Image(width=i)), 100 + i)
    real = _os.pwrite
    monkeypatch.setattr("gp3_ros.recording.writer.os.pwrite",
                        lambda *a: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        w.flush()
    monkeypatch.setattr("gp3_ros.recording.writer.os.pwrite", real)
    assert w.flushed_count == 5 and w.message_count == 9
    assert three_readers(path) == {"/img": list(range(5))}  # the file on disk is untouched
    w.close()
    assert three_readers(path) == {"/img": list(range(9))}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary.statistics.message_count == 9
        for ci in summary.chunk_indexes:  # every chunk index points at a chunk
            f.seek(ci.chunk_start_offset)
            assert f.read(1) == b"\x06"


def test_a_partial_pwrite_is_completed(tmp_path, monkeypatch):
    import os as _os

    real = _os.pwrite
    monkeypatch.setattr("gp3_ros.recording.writer.os.pwrite",
                        lambda fd, data, off: real(fd, bytes(data[:max(1, len(data) // 3)]), off))
    path = tmp_path / "p.mcap"
    with McapBagWriter(path, chunk_size=5000) as w:
        w.add_topic("/img", "sensor_msgs/msg/Image")
        for i in range(30):
            w.write("/img", serialize_message(Image(width=i, data=bytes(900))), i)
    monkeypatch.setattr("gp3_ros.recording.writer.os.pwrite", real)
    assert three_readers(path) == {"/img": list(range(30))}


def test_split_bag_directory_reads_as_one_bag(tmp_path):
    from gp3_ros.recording import BagRecorder, TopicSpec, read_state

    out = tmp_path / "run"
    bag = BagRecorder(out, [TopicSpec("/img", "sensor_msgs/msg/Image")], max_bag_size=60_000,
                      chunk_size=20_000)
    import os as _os
    for i in range(40):  # random payloads: zstd cannot shrink them, so the size splits
        bag.write("/img", serialize_message(Image(width=i, data=_os.urandom(10_000))),
                  1_000 + i * 100_000_000)
    bag.close()
    files = sorted(out.glob("run_*.mcap"))
    assert len(files) > 3
    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["relative_file_paths"] == [f"run_{i}.mcap" for i in range(len(files))]
    assert meta["message_count"] == 40 and meta["version"] == 9
    assert sum(f["message_count"] for f in meta["files"]) == 40
    assert meta["topics_with_message_count"][0]["message_count"] == 40
    qos = meta["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"]
    assert qos[0]["reliability"] == "reliable"  # version 9: a list, not a YAML string
    assert three_readers(out) == {"/img": list(range(40))}
    assert read_state(out)["state"] == "closed"


def test_split_by_duration(tmp_path):
    from gp3_ros.recording import BagRecorder, TopicSpec

    out = tmp_path / "d"
    bag = BagRecorder(out, [TopicSpec("/img", "sensor_msgs/msg/Image")], max_bag_duration_s=1.0)
    for i in range(25):  # 0.1 s apart: 2.4 s -> three files
        bag.write("/img", serialize_message(Image(width=i)), i * 100_000_000)
    bag.close()
    assert bag.files == ["d_0.mcap", "d_1.mcap", "d_2.mcap"]
    assert three_readers(out) == {"/img": list(range(25))}


def test_topic_selection_is_regular_expressions_like_ros2_bag(tmp_path):
    from gp3_ros.recording import select_topics

    names = ["/clock", "/gp3/bev/future", "/gp3/bev/context_past", "/gp3/viz/bev"]
    assert select_topics(names, ["*"], []) == names
    assert select_topics(names, ["/gp3/bev/.*"], []) == names[1:3]
    assert select_topics(names, ["*"], ["/gp3/(bev|viz)/.*"]) == ["/clock"]
    with pytest.raises(InputError, match="matches no topic"):
        select_topics(names, ["/nope"], [])
    with pytest.raises(InputError, match="exclude.*not a regular expression"):
        select_topics(names, ["*"], ["(("])
    with pytest.raises(InputError, match="leave no topic"):
        select_topics(names, ["/clock"], ["/clock"])


def test_a_recorder_on_a_dead_recorders_output_continues_into_a_new_file(tmp_path):
    """Never overwrite what is recorded: a new file of the same recording, the gap recorded."""
    import json

    from gp3_ros.recording import BagRecorder, TopicSpec, read_state, state_path

    out = tmp_path / "run.mcap"
    spec = [TopicSpec("/img", "sensor_msgs/msg/Image")]
    first = BagRecorder(out, spec)
    for i in range(10):
        first.write("/img", serialize_message(Image(width=i)), 1_000_000_000 + i)
    first.flush()
    state = read_state(out)
    assert state["state"] == "recording"
    state["pid"] = 2 ** 22 + 12345  # beyond pid_max: a recorder that is gone
    state_path(out).write_text(json.dumps(state))
    logs = []
    second = BagRecorder(out, spec, log=logs.append)
    for i in range(10, 15):
        second.write("/img", serialize_message(Image(width=i)), 5_000_000_000 + i)
    second.close()
    assert three_readers(out) == {"/img": list(range(10))}  # untouched
    assert three_readers(tmp_path / "run_1.mcap") == {"/img": list(range(10, 15))}
    state = read_state(out)
    assert state["files"] == ["run.mcap", "run_1.mcap"] and state["state"] == "closed"
    gap = state["gaps"][0]
    assert (gap["start_ns"], gap["end_ns"]) == (1_000_000_009, 5_000_000_010)
    assert gap["duration_s"] == 4.0 and any("died" in m for m in logs)
    assert state["topic_counts"] == {"/img": 15}
    # a live recorder's output is refused; a finished recording is replaced by a new run
    live = BagRecorder(tmp_path / "live.mcap", spec)
    state = read_state(tmp_path / "live.mcap")
    state["pid"] = __import__("os").getppid()
    state_path(tmp_path / "live.mcap").write_text(json.dumps(state))
    with pytest.raises(InputError, match="being recorded by pid"):
        BagRecorder(tmp_path / "live.mcap", spec)
    live.close()
    again = BagRecorder(out, spec)
    again.close()
    assert not (tmp_path / "run_1.mcap").exists() and read_state(out)["files"] == ["run.mcap"]


def test_recording_output_errors_are_one_line(tmp_path):
    from gp3_ros.recording import BagRecorder, TopicSpec

    spec = [TopicSpec("/img", "sensor_msgs/msg/Image")]
    with pytest.raises(InputError, match="splitting .* needs a bag directory"):
        BagRecorder(tmp_path / "x.mcap", spec, max_bag_size=1000)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "other.txt").write_text("x")
    with pytest.raises(InputError, match="not empty"):
        BagRecorder(tmp_path / "full", spec)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not __import__("os").access(ro, __import__("os").W_OK):  # root writes anyway
            with pytest.raises(InputError, match="cannot write"):
                McapBagWriter(ro / "x.mcap")
    finally:
        ro.chmod(0o700)
    (tmp_path / "x.txt").write_text("")
    with pytest.raises(InputError, match="cannot write"):  # a file where a directory should be
        McapBagWriter(tmp_path / "x.txt" / "y.mcap")
    with pytest.raises(InputError, match="compression"):
        McapBagWriter(tmp_path / "z.mcap", compression="gzip")


@pytest.mark.slow
@pytest.mark.slow
def test_a_respawn_after_a_clean_exit_continues_and_a_new_run_replaces(tmp_path):
    """Same parent (a launcher's respawn): continue; another parent (a new run): replace."""
    from gp3_ros.recording import read_state

    out = tmp_path / "run.mcap"
    script = textwrap.dedent(f"""
        import sys
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import Image
        from gp3_ros.recording import BagRecorder, TopicSpec
        bag = BagRecorder({str(out)!r}, [TopicSpec("/img", "sensor_msgs/msg/Image")])
        base = int(sys.argv[1])
        for i in range(base, base + 3):
            bag.write("/img", serialize_message(Image(width=i)), 1000 + i)
        bag.close()
    """)
    for base in (0, 10):  # both children of this process: the second is a respawn
        subprocess.run([sys.executable, "-c", script, str(base)], check=True, timeout=60)
    state = read_state(out)
    assert state["files"] == ["run.mcap", "run_1.mcap"] and len(state["gaps"]) == 1
    assert state["topic_counts"] == {"/img": 6}
    # a new run (another parent: the shell) replaces the finished recording
    subprocess.run(["sh", "-c", f"{sys.executable} -c \"$0\" 20; true", script], check=True,
                   timeout=60)
    state = read_state(out)
    assert state["files"] == ["run.mcap"] and state["gaps"] == []
    assert not (tmp_path / "run_1.mcap").exists()
    assert [m.width for _, m in read_bag(out)["/img"]] == [20, 21, 22]
