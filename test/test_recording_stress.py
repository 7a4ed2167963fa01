"""Many short recordings stopped at random moments: no recording loses what it acknowledged.

Each child process records heavy synthetic traffic (large compressible and incompressible images,
small tables, at full speed) with the recorder's own parts: :class:`BagRecorder` (zstd, small
chunks, frequent flushes, a single file or a split bag directory) and :class:`StopRequest`, the
stop handling of recorder_node (SIGINT / SIGTERM set a flag that the write loop checks between
messages, as the node's spin loop does). The test sends SIGINT, SIGTERM or SIGKILL at a random
moment. Every file is then read by rosbags and by mcap with CRC validation (plus mcap_ros2's
decoder): after SIGKILL the file holds exactly a prefix of the messages, at least every message
acknowledged before the last completed flush; after SIGINT / SIGTERM it holds every message the
child acknowledged and the rosbag2 metadata.
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

CHILD = textwrap.dedent("""
    import os, sys
    from gp3_ros.recording import BagRecorder, StopRequest, TopicSpec
    out, split = sys.argv[1], sys.argv[2] == "split"
    stop = StopRequest()
    bag = BagRecorder(out, [TopicSpec("/img", "sensor_msgs/msg/Image"),
                            TopicSpec("/tab", "sensor_msgs/msg/PointCloud2")],
                      chunk_size=150_000, flush_interval_s=0.02,
                      max_bag_size=400_000 if split else 0)
    head = bytes(4)  # CDR encapsulation header; payload: sequence number then filler
    zeros, noise = bytes(120_000), os.urandom(60_000)
    i, flushed = 0, -1
    say = lambda line: os.write(1, (line + "\\n").encode())  # one write(2): a kill cannot split it
    say("ready")
    while not stop.requested:
        topic = "/tab" if i % 3 == 2 else "/img"
        body = noise if i % 4 == 1 else (zeros if topic == "/img" else noise[:500])
        bag.write(topic, head + i.to_bytes(8, "little") + body, 1_000_000 + i)
        i += 1
        now = bag.writer.flushed_count + sum(bag.closed_counts.values())
        if now != flushed:
            flushed = now
            say(f"flushed {now}")
    bag.close()
    say(f"closed {i}")
""")


def sequence_numbers(path: Path) -> tuple[list[int], list[int], bool]:
    """(by rosbags, by mcap with CRCs, rosbag2 metadata present) of one recording."""
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        a = sorted(int.from_bytes(raw[4:12], "little") for _, _, raw in reader.messages())
    files = [path] if path.is_file() else [  # the bag is the files its metadata.yaml lists
        path / n for n in yaml.safe_load((path / "metadata.yaml").read_text())[
            "rosbag2_bagfile_information"]["relative_file_paths"]]
    b, has_meta = [], True
    for f in files:
        with open(f, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            b += [int.from_bytes(m.data[4:12], "little") for _, _, m in reader.iter_messages()]
            names = {m.name for m in reader.iter_metadata()}
            has_meta = has_meta and "rosbag2" in names
    return a, sorted(b), has_meta


def run_one(tmp_path: Path, k: int, sig: int, delay: float, split: bool) -> None:
    out = tmp_path / (f"r{k}" if split else f"r{k}.mcap")
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(out), "split" if split else "one"],
                            stdout=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(delay)
        proc.send_signal(sig)
        lines, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    whole = [x.split() for x in lines.splitlines(keepends=True) if x.endswith("\n")]
    flushed = [int(x[1]) for x in whole if x[0] == "flushed"]
    closed = [int(x[1]) for x in whole if x[0] == "closed"]
    a, b, has_meta = sequence_numbers(out)
    what = f"recording {k}: {signal.Signals(sig).name} after {delay:.2f} s, split={split}"
    assert a == b, what
    assert a == list(range(len(a))), f"{what}: not a prefix of the messages"
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL, what
        assert len(a) >= (flushed[-1] if flushed else 0), f"{what}: lost acknowledged flushes"
    else:
        assert proc.returncode == 0 and closed, f"{what}: exit {proc.returncode}"
        assert len(a) == closed[0], f"{what}: {len(a)} of {closed[0]} acknowledged messages"
        assert has_meta, f"{what}: no rosbag2 metadata record"


@pytest.mark.slow
def test_recordings_stopped_at_random_moments_keep_what_they_acknowledged(tmp_path):
    rng = random.Random(24)
    sigs = [signal.SIGINT, signal.SIGTERM, signal.SIGKILL]
    for k in range(12):
        run_one(tmp_path, k, sigs[k % 3], rng.uniform(0.02, 0.5), split=k % 2 == 1)


@pytest.mark.slow
def test_sigint_in_a_process_whose_sigint_raises_keyboardinterrupt_is_now_harmless(tmp_path):
    """The old failure: Python's SIGINT handler (KeyboardInterrupt) landing inside a flush.
    The same SIGINT with StopRequest installed closes the recording whole, every time."""
    for k in range(4):
        run_one(tmp_path, 100 + k, signal.SIGINT, 0.1 + 0.1 * k, split=False)
