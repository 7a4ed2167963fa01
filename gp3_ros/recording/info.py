"""What a recording holds, from its summaries alone (``gp3 bag info``, like ``ros2 bag info``).

A recording is one ``.mcap`` file (with the continuation files its state file names, see
:mod:`gp3_ros.recording.bag`) or a rosbag2 bag directory (its ``metadata.yaml`` lists the files).
Counts, times and compression come from each file's summary and chunk indexes; per-topic rates
from the message indexes, so nothing is decompressed. A file that is not an MCAP, or one cut
short (no valid footer), is a one-line :class:`InputError`.
"""

from __future__ import annotations

import struct
from pathlib import Path

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import MessageIndex

from gp3_ros.core.errors import InputError
from gp3_ros.recording.bag import read_state
from gp3_ros.recording.writer import MAGIC


def recording_files(path: str | Path) -> list[Path]:
    """The ``.mcap`` files of a recording, in order."""
    path = Path(path)
    if path.is_dir():
        meta = path / "metadata.yaml"
        if not meta.is_file():
            raise InputError(f"{path}: a directory without metadata.yaml is not a rosbag2 bag")
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            names = list(info["relative_file_paths"])
        except (yaml.YAMLError, KeyError, TypeError) as e:
            raise InputError(f"{meta}: not rosbag2 metadata ({e})") from None
        files = [path / n for n in names]
    elif path.is_file():
        state = read_state(path) if path.suffix == ".mcap" else None
        names = (state or {}).get("files") or [path.name]
        files = [path.parent / n for n in names] if names[0] == path.name else [path]
    else:
        raise InputError(f"{path}: no such file or directory")
    for f in files:
        if not f.is_file():
            raise InputError(f"{path}: its file {f.name} is missing")
    return files


def _summary(path: Path):
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise InputError(f"{path}: not an MCAP file (it starts with {head[:8]!r})")
        f.seek(0, 2)
        if f.tell() < 2 * len(MAGIC) + 29:
            raise InputError(f"{path}: truncated ({f.tell()} bytes: no footer)")
        f.seek(-len(MAGIC), 2)
        if f.read(len(MAGIC)) != MAGIC:
            raise InputError(f"{path}: truncated (no footer at its end: the recorder died "
                             "in the middle of a write, or the file was cut)")
        f.seek(0)
        try:
            reader = make_reader(f, validate_crcs=True)
            summary = reader.get_summary()
            profile = reader.get_header().profile
        except (McapError, ValueError, EOFError, OSError, struct.error, KeyError) as e:
            raise InputError(f"{path}: unreadable MCAP summary ({type(e).__name__}: {e}; a "
                             "recording still being written may change under the reader)"
                             ) from None
        if summary is None or summary.statistics is None:
            raise InputError(f"{path}: an MCAP without a summary (not written by a recorder "
                             "that keeps its file complete)")
        try:
            times = _channel_times(f, summary)
        except (McapError, ValueError, EOFError, struct.error) as e:
            raise InputError(f"{path}: unreadable message index ({type(e).__name__}: {e})"
                             ) from None
    return profile, summary, times


def _channel_times(f, summary) -> dict[int, list[int]]:
    """channel id -> [first, last, count] log time from the message indexes."""
    out: dict[int, list[int]] = {}
    for ci in summary.chunk_indexes:
        for cid, offset in ci.message_index_offsets.items():
            f.seek(offset)
            stream = ReadDataStream(f)
            stream.read1()  # opcode
            stream.read8()  # length
            index = MessageIndex.read(stream)
            if not index.records:
                continue
            ts = [t for t, _ in index.records]
            lo, hi = min(ts), max(ts)
            cur = out.setdefault(cid, [lo, hi, 0])
            cur[0], cur[1], cur[2] = min(cur[0], lo), max(cur[1], hi), cur[2] + len(ts)
    return out


def bag_info(path: str | Path) -> dict:
    """``{"path", "files": [...], "size_bytes", "duration_s", "start_ns", "end_ns",
    "message_count", "compression": {name: chunks}, "topics": [{"name", "type", "count",
    "rate_hz"}], "gaps": [...]}``."""
    path = Path(path)
    files = recording_files(path)
    topics: dict[str, dict] = {}
    per_file, compression = [], {}
    start, end, total, size = None, 0, 0, 0
    for f in files:
        profile, summary, times = _summary(f)
        st = summary.statistics
        fsize = f.stat().st_size
        size += fsize
        total += st.message_count
        if st.message_count:
            start = st.message_start_time if start is None else min(start,
                                                                     st.message_start_time)
            end = max(end, st.message_end_time)
        for ci in summary.chunk_indexes:
            name = ci.compression or "none"
            compression[name] = compression.get(name, 0) + 1
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            t = topics.setdefault(ch.topic, {"name": ch.topic,
                                             "type": schema.name if schema else "",
                                             "count": 0, "first_ns": None, "last_ns": None})
            t["count"] += int(st.channel_message_counts.get(cid, 0))
            if cid in times:
                lo, hi, _ = times[cid]
                t["first_ns"] = lo if t["first_ns"] is None else min(t["first_ns"], lo)
                t["last_ns"] = hi if t["last_ns"] is None else max(t["last_ns"], hi)
        per_file.append({"path": f.name, "size_bytes": fsize, "message_count": st.message_count,
                         "profile": profile, "chunks": len(summary.chunk_indexes)})
    out_topics = []
    for t in topics.values():
        span = (t["last_ns"] - t["first_ns"]) / 1e9 if t["first_ns"] is not None else 0.0
        out_topics.append({"name": t["name"], "type": t["type"], "count": t["count"],
                           "rate_hz": round((t["count"] - 1) / span, 3) if span > 0 else 0.0})
    state = read_state(path) if path.suffix == ".mcap" or path.is_dir() else None
    return {"path": str(path), "kind": "directory" if path.is_dir() else "file",
            "files": per_file, "size_bytes": size, "message_count": total,
            "start_ns": start or 0, "end_ns": end,
            "duration_s": round((end - start) / 1e9, 3) if start is not None else 0.0,
            "compression": compression, "topics": sorted(out_topics, key=lambda t: t["name"]),
            "gaps": (state or {}).get("gaps", []),
            "recorder_state": (state or {}).get("state", "")}


def format_info(info: dict) -> str:
    """The ``ros2 bag info``-style text."""
    def human(n: float) -> str:
        for unit in ("B", "KiB", "MiB", "GiB"):
            if n < 1024 or unit == "GiB":
                return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
            n /= 1024
        return ""

    comp = ", ".join(f"{k} ({v} chunks)" for k, v in sorted(info["compression"].items()))
    lines = [f"Files:             {', '.join(f['path'] for f in info['files'])}",
             f"Bag size:          {human(info['size_bytes'])}",
             "Storage id:        mcap",
             f"Duration:          {info['duration_s']:.3f} s",
             f"Start:             {info['start_ns'] / 1e9:.3f} (ns {info['start_ns']})",
             f"End:               {info['end_ns'] / 1e9:.3f} (ns {info['end_ns']})",
             f"Messages:          {info['message_count']}",
             f"Chunk compression: {comp or 'no chunks'}"]
    width = max((len(t["name"]) for t in info["topics"]), default=0)
    for i, t in enumerate(info["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}Topic: {t['name']:<{width}} | Type: {t['type']} | "
                     f"Count: {t['count']} | Rate: {t['rate_hz']:.2f} Hz | "
                     "Serialization Format: cdr")
    for g in info["gaps"]:
        dur = f" ({g['duration_s']} s)" if "duration_s" in g else ""
        lines.append(f"Missing span:      {g.get('after_file')} -> {g.get('before_file')}: log "
                     f"time {g.get('start_ns')} .. {g.get('end_ns')} ns{dur} (the recorder "
                     f"pid {g.get('previous_pid')} died)")
    return "\n".join(lines)
