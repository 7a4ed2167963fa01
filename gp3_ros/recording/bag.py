"""A recording as ``ros2 bag record`` makes one: a single ``.mcap`` file, or a rosbag2 bag
directory split by size and duration, and one that continues after its recorder died.

Output ``run.mcap`` is one file (the default); any other path is a bag directory
``run/run_0.mcap, run/run_1.mcap, ..., run/metadata.yaml`` (rosbag2 Jazzy's layout, version 9),
split when a file reaches ``max_bag_size`` bytes or spans ``max_bag_duration_s``.

Every recording keeps a state file beside its data (:func:`state_path`: ``run.mcap.recorder.json``
or ``run/recorder.json``, written atomically) with the recorder's pid and parent pid, its files,
its counts and ``gaps``. A recorder that finds its output's state still ``recording`` under a pid
that is gone (its predecessor died: SIGKILL, a crash), or ``closed`` by a predecessor with the same
parent (a launcher's respawn after any exit), never overwrites or truncates what was recorded: it
continues into a new file of the same recording (``run_1.mcap`` beside
``run.mcap``, or the next file of the bag directory) and records the missing time span, from the
last message the dead recorder flushed to the first one it writes itself, in the state file's
``gaps`` (and in ``metadata.yaml``'s ``custom_data`` for a directory).
"""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_atomic, write_json_atomic
from gp3_ros.recording.writer import McapBagWriter, bag_metadata_yaml

STATE_VERSION = 1


@dataclass(frozen=True)
class TopicSpec:
    name: str
    type_name: str
    qos: str | None = None


def select_topics(names: list[str], include: list[str], exclude: list[str]) -> list[str]:
    """``names`` kept by ``include`` (regular expressions matched against the whole name, as
    ``ros2 bag record -e``; ``*`` alone means every topic) less those ``exclude`` matches
    (``-x``). An expression that is not valid, or an include that matches nothing, is an error."""

    def compile_all(patterns: list[str], what: str) -> list[re.Pattern]:
        out = []
        for p in patterns:
            try:
                out.append(re.compile(".*" if p == "*" else p))
            except re.error as e:
                raise InputError(f"{what}: {p!r} is not a regular expression ({e})") from None
        return out

    inc, exc = compile_all(include, "topics"), compile_all([e for e in exclude if e], "exclude")
    for p, rx in zip(include, inc):
        if not any(rx.fullmatch(n) for n in names):
            raise InputError(f"topics: {p!r} matches no topic (known: {', '.join(names)})")
    kept = [n for n in names if any(rx.fullmatch(n) for rx in inc)
            and not any(rx.fullmatch(n) for rx in exc)]
    if not kept:
        raise InputError(f"topics {include} less exclude {exclude} leave no topic to record")
    return kept


def state_path(output: str | Path) -> Path:
    """The recorder's state file of ``output`` (a launcher reads ``gaps`` there)."""
    output = Path(output)
    return (output.with_name(output.name + ".recorder.json") if output.suffix == ".mcap"
            else output / "recorder.json")


def read_state(output: str | Path) -> dict | None:
    try:
        return json.loads(state_path(output).read_text())
    except (FileNotFoundError, NotADirectoryError):
        return None
    except (OSError, ValueError) as e:
        raise InputError(f"recording state {state_path(output)}: unreadable ({e})") from None


def _alive(pid: int) -> bool:
    if pid <= 0 or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie (a dead child its parent has not reaped yet) is gone for our purpose
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _last_flushed_ns(path: Path) -> int | None:
    """Log time of the last message a file holds (from its summary), None if unreadable."""
    # lz4, zstandard: loaded on first use, not when this module is imported
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            stats = make_reader(f).get_summary().statistics
        return int(stats.message_end_time) if stats and stats.message_count else None
    except Exception:  # a foreign or broken file: its end is unknown, the gap still recorded
        return None


class BagRecorder:
    """Write messages to ``output`` (see the module docstring); ``close()`` at the end."""

    def __init__(self, output: str | Path, topics: list[TopicSpec], *, compression: str = "zstd",
                 chunk_size: int = 1 << 20, flush_interval_s: float = 1.0,
                 max_bag_size: int = 0, max_bag_duration_s: float = 0.0, log=None):
        self.output = Path(output)
        self.single = self.output.suffix == ".mcap"
        if self.single and (max_bag_size or max_bag_duration_s):
            raise InputError(f"output {self.output}: splitting (max_bag_size / "
                             "max_bag_duration) needs a bag directory (a path without .mcap)")
        self.topics = list(topics)
        self.options = dict(compression=compression, chunk_size=chunk_size,
                            flush_interval_s=flush_interval_s)
        self.max_bag_size = int(max_bag_size)
        self.max_bag_duration_ns = int(max_bag_duration_s * 1e9)
        self.log = log or (lambda msg: None)
        self.closed_files: list[dict] = []  # rosbag2 file entries of the files already closed
        self.closed_counts: dict[str, int] = {}
        self.gaps: list[dict] = []
        self._open_gap: dict | None = None
        index = self._prepare()
        self.writer: McapBagWriter | None = None
        self._index = index
        self._open(index)

    # --------------------------------------------------------------- start / continue
    def _file(self, index: int) -> Path:
        if self.single:
            return self.output if index == 0 else self.output.with_name(
                f"{self.output.stem}_{index}.mcap")
        return self.output / f"{self.output.name}_{index}.mcap"

    def _prepare(self) -> int:
        """The index of the first file to write: 0, or the next one after a dead recorder's."""
        state = read_state(self.output)
        if not self.single:
            try:
                self.output.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise InputError(f"output {self.output}: cannot create ({e.strerror})") from None
            if state is None and any(self.output.iterdir()):
                raise InputError(f"output {self.output}: a directory that is not empty and no "
                                 "recording of ours (ros2 bag record refuses it too)")
        respawn = (state is not None and state.get("state") == "closed"
                   and state.get("pid") != os.getpid() and os.getppid() != 1
                   and state.get("parent_pid") == os.getppid())
        if state is None or (state.get("state") == "closed" and not respawn):
            if state is not None and not self.single:
                raise InputError(f"output {self.output}: a finished recording is there already")
            if state is not None:  # our own finished recording at that path: a new run
                for name in state.get("files", [])[1:]:  # its continuation files go with it
                    (self.output.parent / name).unlink(missing_ok=True)
            return 0
        pid = int(state.get("pid", 0))
        if _alive(pid) and not respawn:
            raise InputError(f"output {self.output} is being recorded by pid {pid}")
        files = list(state.get("files", []))
        base = self.output.parent if self.single else self.output
        last = base / files[-1] if files else None
        start = _last_flushed_ns(last) if last is not None and last.exists() else None
        self.closed_files = list(state.get("closed_files", []))
        for name in files[len(self.closed_files):]:
            p = base / name
            self.closed_files.append(_file_entry(p))
        self.closed_counts = {}
        for name in files:
            for topic, n in _topic_counts(base / name).items():
                self.closed_counts[topic] = self.closed_counts.get(topic, 0) + n
        self.gaps = list(state.get("gaps", []))
        index = int(state.get("next_index", len(files)))
        self._open_gap = {"after_file": files[-1] if files else None,
                          "before_file": self._file(index).name, "start_ns": start,
                          "end_ns": None, "previous_pid": pid}
        self.gaps.append(self._open_gap)
        self.log(f"the recorder of {self.output} (pid {pid}) "
                 f"{'exited' if respawn else 'died'}: continuing into "
                 f"{self._file(index).name}; messages after "
                 f"{'an unknown time' if start is None else f'log time {start} ns'} are missing "
                 "until this recorder's first message")
        return index

    def _open(self, index: int) -> None:
        path = self._file(index)
        self.writer = McapBagWriter(path, **self.options)
        for t in self.topics:
            self.writer.add_topic(t.name, t.type_name, t.qos)
        self._topic_meta = dict(self.writer.topics)
        self.writer.flush()
        self._index = index
        self._save_state("recording")

    # --------------------------------------------------------------- writing
    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        w = self.writer
        if self._should_split(log_time_ns):
            self._split()
            w = self.writer
        w.write(topic, data, log_time_ns, publish_time_ns)
        if self._open_gap is not None:
            self._close_gap(int(log_time_ns))

    def _should_split(self, log_ns: int) -> bool:
        w = self.writer
        if w.message_count == 0:
            return False
        if self.max_bag_size and w.size >= self.max_bag_size:
            return True
        start = w.start_ns
        return bool(self.max_bag_duration_ns and start is not None
                    and log_ns - start >= self.max_bag_duration_ns)

    def _split(self) -> None:
        w = self.writer
        self._retire(w)
        self._open(self._index + 1)
        self.log(f"split: {w.path.name} closed, recording into {self.writer.path.name}")

    def _retire(self, w: McapBagWriter) -> None:
        w.close(self._metadata_yaml([w]))
        self.closed_files.append(w.file_info())
        for name, n in w.topic_counts().items():
            self.closed_counts[name] = self.closed_counts.get(name, 0) + n

    def _close_gap(self, end_ns: int) -> None:
        gap = self._open_gap
        gap["end_ns"] = end_ns
        if gap["start_ns"] is not None:
            gap["duration_s"] = round((end_ns - gap["start_ns"]) / 1e9, 3)
        self._open_gap = None
        self.log(f"missing time span of {self.output}: log time {gap['start_ns']} .. {end_ns} ns"
                 + (f" ({gap['duration_s']} s)" if "duration_s" in gap else ""))
        self._save_state("recording")

    def flush(self) -> None:
        self.writer.flush()

    @property
    def message_count(self) -> int:
        return sum(self.topic_counts().values())

    def topic_counts(self) -> dict[str, int]:
        """topic -> messages written (acknowledged) in every file of the recording."""
        counts = dict(self.closed_counts)
        if self.writer is not None:
            for name, n in self.writer.topic_counts().items():
                counts[name] = counts.get(name, 0) + n
        return counts

    @property
    def files(self) -> list[str]:
        open_file = [self.writer.path.name] if self.writer is not None else []
        return [f["path"] for f in self.closed_files] + open_file

    def close(self) -> None:
        if self.writer is None:
            return
        w = self.writer
        self._retire(w)
        self.writer = None
        self._save_state("closed", files=[f["path"] for f in self.closed_files])

    # --------------------------------------------------------------- metadata
    def _metadata_yaml(self, writers: list) -> str:
        """The bag's metadata so far (every file of it), with the gaps in custom_data."""
        custom = {"gp3_gaps": json.dumps(self.gaps)} if self.gaps else {}
        counts = dict(self.closed_counts)
        for w in writers:
            for name, n in w.topic_counts().items():
                counts[name] = counts.get(name, 0) + n
        return bag_metadata_yaml(list(self._topic_meta.values()), counts,
                                 self.closed_files + [w.file_info() for w in writers], custom)

    def _save_state(self, state: str, files: list[str] | None = None) -> None:
        if files is None:
            files = self.files
        counts = self.topic_counts()
        write_json_atomic(state_path(self.output), {
            "format_version": STATE_VERSION, "state": state, "pid": os.getpid(),
            "parent_pid": os.getppid(),
            "output": str(self.output), "files": files, "closed_files": self.closed_files,
            "next_index": self._index + 1, "message_count": sum(counts.values()),
            "topic_counts": counts, "gaps": self.gaps, "updated": time.time()})
        if not self.single:
            writers = [self.writer] if self.writer is not None and state != "closed" else []
            write_atomic(self.output / "metadata.yaml", self._metadata_yaml(writers))


def _file_entry(path: Path) -> dict:
    """A rosbag2 ``files`` entry of an existing file, from its summary (empty if unreadable)."""
    # lz4, zstandard: loaded on first use, not when this module is imported
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            stats = make_reader(f).get_summary().statistics
        start, end, n = stats.message_start_time, stats.message_end_time, stats.message_count
    except Exception:
        start = end = n = 0
    return {"path": path.name, "starting_time": {"nanoseconds_since_epoch": int(start)},
            "duration": {"nanoseconds": int(max(0, end - start))}, "message_count": int(n)}


def _topic_counts(path: Path) -> dict[str, int]:
    # lz4, zstandard: loaded on first use, not when this module is imported
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        return {summary.channels[cid].topic: int(n)
                for cid, n in summary.statistics.channel_message_counts.items()}
    except Exception:
        return {}
