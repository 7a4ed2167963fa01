"""A rosbag2-compatible MCAP writer whose file is a complete, valid MCAP after every flush.

The file is written in place, not through a temporary file: a recording must survive its
recorder being killed. Messages collect in memory; :meth:`McapBagWriter.flush` (when the chunk
exceeds ``chunk_size`` bytes uncompressed, at least every ``flush_interval_s``, and at close)
compresses them into one chunk (zstd by default, lz4 or none, as rosbag2's MCAP storage does) and
writes the chunk, its message indexes and then the file's tail (data end, summary with the chunk
indexes, footer, magic) at the end of the data section in one positioned write, after a copy of
the previous tail has been written beyond where the new one will end, and then cuts the file at
the new tail's end. SIGKILL can cut a large write short between two pages: cut in the chunk's
write, the file still ends with the previous tail, whose indexes name only what the previous
flush wrote, and rosbags (which refuses a file without a valid footer) reads every message up
to it. The one write that is not covered so is the copy of the tail itself, the only one that
extends the file before the cut: a SIGKILL inside it (a window the tail's size, up to a few
hundred KB after an hour, where it was the chunk's and the tail's) still leaves a file whose
end is no footer (the messages are all on disk; the next flush's tail is missing).

State changes only after a write succeeded: a flush builds every byte it will write from the
committed state, writes them, and only then replaces the committed state in one assignment. A
flush that raises (a full disk, or an exception that interrupts it) leaves the writer as it was,
and the next flush writes the same chunk at the same offset again. The chunk indexes are kept
encoded, so a flush costs the same after 5,000 chunks as after one (re-encoding them all on every
flush took 72 ms at 3,461 chunks and was where an interrupting signal nearly always landed).
The records themselves are encoded by the ``mcap`` package (``mcap.records``).
"""

from __future__ import annotations

import os
import struct
import time
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import yaml
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, Message,
                          MessageIndex, Metadata, MetadataIndex, Schema, Statistics,
                          SummaryOffset)

from gp3_ros.core.errors import InputError
from gp3_ros.recording.msgdefs import message_definition, type_hash

MAGIC = b"\x89MCAP0\r\n"

#: chunk compressions (the MCAP names; "none" writes uncompressed chunks)
COMPRESSIONS = ("zstd", "lz4", "none")
#: zstd level 1: 61x on the stack's chunks at 0.5 ms per 1.2 MB chunk (issue 24's measurement)
ZSTD_LEVEL = 1

#: QoS policies as rosbag2 (metadata version 9, Jazzy) writes them: rmw's policy names
_HISTORY = ("keep_last", "keep_all")
_RELIABILITY = ("reliable", "best_effort")
_DURABILITY = ("transient_local", "volatile")
_INFINITE = {"sec": 2147483647, "nsec": 4294967295}


def qos_yaml(reliability: str = "reliable", durability: str = "volatile", depth: int = 10,
             history: str = "keep_last") -> str:
    """``offered_qos_profiles`` of one publisher, in rosbag2's YAML form (a list of profiles)."""
    for value, table, what in ((reliability, _RELIABILITY, "reliability"),
                               (durability, _DURABILITY, "durability"),
                               (history, _HISTORY, "history")):
        if value not in table:
            raise InputError(f"qos {what} = {value!r} must be one of {sorted(table)}")
    profile = {"history": history, "depth": int(depth), "reliability": reliability,
               "durability": durability, "deadline": dict(_INFINITE),
               "lifespan": dict(_INFINITE), "liveliness": "automatic",
               "liveliness_lease_duration": dict(_INFINITE),
               "avoid_ros_namespace_conventions": False}
    return yaml.safe_dump([profile], sort_keys=False)


def compressor(compression: str):
    """``(mcap compression name, bytes -> bytes)`` for ``compression`` in :data:`COMPRESSIONS`."""
    if compression == "zstd":
        # lz4, zstandard: loaded on first use, not when this module is imported
        import zstandard

        z = zstandard.ZstdCompressor(level=ZSTD_LEVEL)
        return "zstd", z.compress
    if compression == "lz4":
        import lz4.frame

        return "lz4", lz4.frame.compress
    if compression == "none":
        return "", bytes
    raise InputError(f"compression = {compression!r} must be one of {list(COMPRESSIONS)}")


def _encode(record) -> bytes:
    out = RecordBuilder()
    record.write(out)
    return out.end()


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: str
    channel_id: int
    type_hash: str
    sequence: int = 0


@dataclass(frozen=True)
class _Committed:
    """What is on disk, and what waits to go there: replaced as a whole, never mutated."""
    data_end: int  # the data section ends here (the tail follows)
    file_end: int
    chunk_indexes: bytes = b""  # encoded ChunkIndex records, in file order
    chunk_count: int = 0
    metadata_indexes: bytes = b""
    metadata_count: int = 0
    counts: dict = field(default_factory=dict)  # channel id -> messages on disk
    message_count: int = 0
    start_ns: int | None = None
    end_ns: int = 0
    # not on disk yet: (channel id, log ns, encoded Message record) and data-section records
    messages: list = field(default_factory=list)
    records: list = field(default_factory=list)
    pending_bytes: int = 0


class McapBagWriter:
    """Write CDR-serialised ROS 2 messages to one MCAP file that rosbag2 / rosbags can read."""

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20, flush_interval_s: float = 1.0,
                 compression: str = "zstd"):
        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise InputError(f"recording path {self.path} must end in .mcap")
        self.compression, self._compress = compressor(compression)
        self.chunk_size = int(chunk_size)
        self.flush_interval_s = float(flush_interval_s)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as e:
            raise InputError(f"recording path {self.path}: cannot write ({e.strerror})") from None
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topics: dict[str, _Topic] = {}
        self._closed = False
        head = RecordBuilder()
        head.write(MAGIC)
        Header(profile="ros2", library="gp3_ros.recording").write(head)
        data = head.end()
        self._pwrite(data, 0)
        self._state = _Committed(data_end=len(data), file_end=len(data))
        self._tail_written = False
        self._last_flush = time.monotonic()
        self.flush()

    @property
    def topics(self) -> dict[str, _Topic]:
        return self._topics

    @property
    def message_count(self) -> int:
        """Messages written (acknowledged), flushed or not."""
        return self._state.message_count + len(self._state.messages)

    @property
    def flushed_count(self) -> int:
        """Messages on disk: a reader of the file finds exactly these, whatever happens next."""
        return self._state.message_count

    @property
    def size(self) -> int:
        """Bytes on disk plus the uncompressed messages waiting for the next flush."""
        return self._state.file_end + self._state.pending_bytes

    @property
    def start_ns(self) -> int | None:
        s = self._state
        times = [m[1] for m in s.messages]
        if s.start_ns is not None:
            times.append(s.start_ns)
        return min(times) if times else None

    @property
    def end_ns(self) -> int:
        return max([self._state.end_ns] + [m[1] for m in self._state.messages])

    def topic_counts(self) -> dict[str, int]:
        """topic -> messages written (flushed or not)."""
        s = self._state
        counts = dict(s.counts)
        for cid, _, _ in s.messages:
            counts[cid] = counts.get(cid, 0) + 1
        return {t.name: counts.get(t.channel_id, 0) for t in self._topics.values()}

    def add_topic(self, topic: str, type_name: str, qos: str | None = None) -> None:
        """Register ``topic`` of ``type_name`` (``pkg/msg/Type``) with its offered QoS YAML."""
        if topic in self._topics:
            return
        pkg, _, name = type_name.partition("/msg/")
        if not name:
            raise InputError(f"message type {type_name!r} is not of the form pkg/msg/Type")
        schema_name = f"{pkg}/msg/{name}"
        records = []
        schema = self._schemas.get(schema_name)
        if schema is None:
            schema = Schema(id=len(self._schemas) + 1, encoding="ros2msg", name=schema_name,
                            data=message_definition(schema_name).encode())
            records.append(_encode(schema))
        digest = type_hash(schema_name)
        qos = qos if qos is not None else qos_yaml()
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding="cdr", schema_id=schema.id,
                          metadata={"offered_qos_profiles": qos, "topic_type_hash": digest})
        records.append(_encode(channel))
        s = self._state
        self._state = replace(s, records=s.records + records)
        self._schemas[schema_name] = schema
        self._channels[cid] = channel
        self._topics[topic] = _Topic(topic, schema_name, qos, cid, digest)

    def write(self, topic: str, data: bytes, log_time_ns: int, publish_time_ns: int | None = None
              ) -> None:
        """One serialised message (``log_time``: when it was received)."""
        t = self._topics.get(topic)
        if t is None:
            raise InputError(f"topic {topic!r} was not added to the recording")
        if self._closed:
            raise InputError(f"recording {self.path} is closed")
        log_ns = int(log_time_ns)
        record = _encode(Message(
            channel_id=t.channel_id, log_time=log_ns, data=bytes(data),
            publish_time=int(publish_time_ns if publish_time_ns is not None else log_ns),
            sequence=t.sequence + 1))
        t.sequence += 1
        s = self._state
        s.messages.append((t.channel_id, log_ns, record))  # the one step that acknowledges it
        self._state = replace(s, pending_bytes=s.pending_bytes + len(record))
        if (self._state.pending_bytes >= self.chunk_size
                or time.monotonic() - self._last_flush >= self.flush_interval_s):
            self.flush()

    def flush(self) -> None:
        """Write the messages in memory as one chunk and rewrite the tail: the file is complete
        after this. Nothing changes unless the write succeeded."""
        s = self._state
        messages, records = list(s.messages), list(s.records)
        if not messages and not records and self._tail_written:
            self._last_flush = time.monotonic()
            return  # nothing new: the file on disk is complete already
        body = RecordBuilder()
        for r in records:
            body.write(r)
        new = {"chunk_indexes": s.chunk_indexes, "chunk_count": s.chunk_count,
               "counts": s.counts, "message_count": s.message_count, "start_ns": s.start_ns,
               "end_ns": s.end_ns}
        if messages:
            chunk = b"".join(m[2] for m in messages)
            indexes: dict[int, MessageIndex] = {}
            offset = 0
            for cid, log_ns, rec in messages:
                indexes.setdefault(cid, MessageIndex(cid, [])).records.append((log_ns, offset))
                offset += len(rec)
            first = min(m[1] for m in messages)
            last = max(m[1] for m in messages)
            compressed = self._compress(chunk)
            start = s.data_end + body.count
            Chunk(compression=self.compression, data=compressed, message_end_time=last,
                  message_start_time=first, uncompressed_crc=zlib.crc32(chunk),
                  uncompressed_size=len(chunk)).write(body)
            length = s.data_end + body.count - start
            offsets = {}
            index_start = body.count
            for cid, index in indexes.items():
                offsets[cid] = s.data_end + body.count
                index.write(body)
            chunk_index = _encode(ChunkIndex(
                chunk_length=length, chunk_start_offset=start, compression=self.compression,
                compressed_size=len(compressed), message_end_time=last,
                message_index_length=body.count - index_start, message_index_offsets=offsets,
                message_start_time=first, uncompressed_size=len(chunk)))
            counts = dict(s.counts)
            for cid, index in indexes.items():
                counts[cid] = counts.get(cid, 0) + len(index.records)
            new = {"chunk_indexes": s.chunk_indexes + chunk_index,
                   "chunk_count": s.chunk_count + 1, "counts": counts,
                   "message_count": s.message_count + len(messages),
                   "start_ns": first if s.start_ns is None else min(s.start_ns, first),
                   "end_ns": max(s.end_ns, last)}
        data = body.end()
        data_end = s.data_end + len(data)
        tail = self._tail(data_end, new["chunk_indexes"], new["chunk_count"], new["counts"],
                          new["message_count"], new["start_ns"], new["end_ns"],
                          s.metadata_indexes, s.metadata_count)
        file_end = data_end + len(tail)
        if self._tail_written:
            # SIGKILL lands between the pages of a large write (a short write), so the new bytes
            # go over the old tail only once a copy of that tail ends the file beyond them: a
            # write cut short leaves the last flush's file, read from its end (the bytes between
            # are in no index); the cut to the new tail's end is one call.
            self._pwrite(self._tail(file_end, s.chunk_indexes, s.chunk_count, s.counts,
                                    s.message_count, s.start_ns, s.end_ns, s.metadata_indexes,
                                    s.metadata_count), file_end)
        self._pwrite(data + tail, s.data_end)
        os.ftruncate(self._fd, file_end)
        rest = s.messages[len(messages):]
        self._state = _Committed(  # the commit: one assignment
            data_end=data_end, file_end=file_end, metadata_indexes=s.metadata_indexes,
            metadata_count=s.metadata_count, messages=rest, records=s.records[len(records):],
            pending_bytes=sum(len(m[2]) for m in rest), **new)
        self._tail_written = True
        self._last_flush = time.monotonic()

    def _pwrite(self, data: bytes, offset: int) -> None:
        view = memoryview(data)
        while view:
            n = os.pwrite(self._fd, view, offset)
            view, offset = view[n:], offset + n

    def _tail(self, data_end: int, chunk_indexes: bytes, chunk_count: int, counts: dict,
              message_count: int, start_ns: int | None, end_ns: int, metadata_indexes: bytes,
              metadata_count: int) -> bytes:
        """DataEnd, summary (schemas, channels, statistics, chunk and metadata indexes, summary
        offsets), footer and magic, for a data section ending at ``data_end``."""
        out = RecordBuilder()
        DataEnd(data_section_crc=0).write(out)
        summary_start = data_end + out.count
        summary = RecordBuilder()
        groups = []

        def group(opcode, encoded: bytes) -> None:
            if encoded:
                groups.append(SummaryOffset(group_opcode=opcode,
                                            group_start=summary_start + summary.count,
                                            group_length=len(encoded)))
                summary.write(encoded)

        group(Opcode.SCHEMA, b"".join(_encode(r) for r in self._schemas.values()))
        group(Opcode.CHANNEL, b"".join(_encode(r) for r in self._channels.values()))
        group(Opcode.STATISTICS, _encode(Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts={cid: counts.get(cid, 0) for cid in self._channels},
            chunk_count=chunk_count, message_count=message_count, message_end_time=end_ns,
            message_start_time=start_ns or 0, metadata_count=metadata_count,
            schema_count=len(self._schemas))))
        group(Opcode.CHUNK_INDEX, chunk_indexes)
        group(Opcode.METADATA_INDEX, metadata_indexes)
        offsets_start = summary_start + summary.count
        for g in groups:
            g.write(summary)
        summary_bytes = summary.end()
        crc = zlib.crc32(summary_bytes)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offsets_start),
                         crc)
        out.write(summary_bytes)
        Footer(summary_start=summary_start, summary_offset_start=offsets_start,
               summary_crc=crc).write(out)
        out.write(MAGIC)
        return out.end()

    def add_metadata(self, name: str, values: dict[str, str]) -> None:
        """A Metadata record (written with the next flush)."""
        self.flush()  # the record then starts exactly at the committed data end
        s = self._state
        record = _encode(Metadata(name, {str(k): str(v) for k, v in values.items()}))
        index = _encode(MetadataIndex(offset=s.data_end, length=len(record), name=name))
        self._state = replace(s, records=s.records + [record],
                              metadata_indexes=s.metadata_indexes + index,
                              metadata_count=s.metadata_count + 1)
        self.flush()

    def close(self, metadata_yaml: str | None = None) -> None:
        """Flush, add the ``rosbag2`` metadata record and close the file."""
        if self._closed:
            return
        self.add_metadata("rosbag2", {"serialized_metadata": metadata_yaml
                                      or self.metadata_yaml()})
        os.close(self._fd)
        self._closed = True

    def file_info(self) -> dict:
        """This file's entry of a rosbag2 ``files`` list."""
        start = self.start_ns or 0
        return {"path": self.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": max(0, self.end_ns - start)},
                "message_count": self.message_count}

    def metadata_yaml(self) -> str:
        """The rosbag2 metadata of a bag made of this one file."""
        return bag_metadata_yaml(list(self._topics.values()), self.topic_counts(),
                                 [self.file_info()])

    def __enter__(self) -> "McapBagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def bag_metadata_yaml(topics: list, counts: dict[str, int], files: list[dict],
                      custom_data: dict | None = None) -> str:
    """rosbag2's ``metadata.yaml`` (version 9, Jazzy): ``topics`` (the writer's topic records),
    per-topic ``counts`` and the ``files`` entries (:meth:`McapBagWriter.file_info`)."""
    starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in files if f["message_count"]]
    ends = [f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
            for f in files if f["message_count"]]
    start = min(starts, default=0)
    info = {"rosbag2_bagfile_information": {
        "version": 9, "storage_identifier": "mcap",
        "duration": {"nanoseconds": max(0, max(ends, default=0) - start)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f["message_count"] for f in files),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type_name,
                                "serialization_format": "cdr",
                                # version 9: a YAML list here (the channel keeps the string)
                                "offered_qos_profiles": yaml.safe_load(t.qos) or [],
                                "type_description_hash": t.type_hash},
             "message_count": int(counts.get(t.name, 0))} for t in topics],
        # chunk compression is the MCAP storage's own (rosbag2's storage preset): rosbag2's
        # file/message compression stays off, so ros2 bag play reads the chunks as they are
        "compression_format": "", "compression_mode": "",
        "relative_file_paths": [f["path"] for f in files],
        "files": files,
        "custom_data": {str(k): str(v) for k, v in (custom_data or {}).items()},
        "ros_distro": "jazzy"}}
    return yaml.safe_dump(info, sort_keys=False)
