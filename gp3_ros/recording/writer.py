"""A rosbag2-compatible MCAP writer whose file is a complete, valid MCAP after every flush.

The file is written in place, not through a temporary file: a recording must survive its
recorder being killed. Messages collect in an in-memory chunk; :meth:`McapBagWriter.flush` (when
the chunk exceeds ``chunk_size`` bytes, at least every ``flush_interval_s``, and at close) appends
the chunk and its message indexes to the data section and then rewrites the file's tail (data
end, summary with the chunk indexes, footer, magic) after it, in ONE positioned write. So at any
moment the file on disk is a readable MCAP holding every message up to the last flush: rosbags,
which refuses a file without a valid footer, reads a recording whose recorder got SIGKILL. The
records themselves are encoded by the ``mcap`` package (``mcap.records``).
"""

from __future__ import annotations

import os
import struct
import time
import zlib
from dataclasses import dataclass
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


@dataclass
class _Topic:
    name: str
    type_name: str
    qos: str
    channel_id: int
    type_hash: str
    count: int = 0


class McapBagWriter:
    """Write CDR-serialised ROS 2 messages to one MCAP file that rosbag2 / rosbags can read."""

    def __init__(self, path: str | Path, chunk_size: int = 1 << 20, flush_interval_s: float = 1.0):
        self.path = Path(path)
        if self.path.suffix != ".mcap":
            raise InputError(f"recording path {self.path} must end in .mcap")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.chunk_size = int(chunk_size)
        self.flush_interval_s = float(flush_interval_s)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        self._schemas: dict[str, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._topics: dict[str, _Topic] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._pending = RecordBuilder()  # data-section records not yet on disk (schemas, ...)
        self._new_chunk()
        self._first_ns: int | None = None
        self._last_ns = 0
        self._count = 0
        self._metadata_count = 0
        self._closed = False
        head = RecordBuilder()
        head.write(MAGIC)
        Header(profile="ros2", library="gp3_ros.recording").write(head)
        data = head.end()
        os.pwrite(self._fd, data, 0)
        self._data_end = len(data)  # the data section ends here (the tail follows)
        self._last_flush = time.monotonic()
        self._tail_written = False
        self.flush()

    def _new_chunk(self) -> None:
        self._chunk = RecordBuilder()
        self._chunk_index: dict[int, MessageIndex] = {}
        self._chunk_start = self._chunk_end = 0
        self._chunk_messages = 0

    @property
    def topics(self) -> dict[str, _Topic]:
        return self._topics

    @property
    def message_count(self) -> int:
        return self._count

    def add_topic(self, topic: str, type_name: str, qos: str | None = None) -> None:
        """Register ``topic`` of ``type_name`` (``pkg/msg/Type``) with its offered QoS YAML."""
        if topic in self._topics:
            return
        pkg, _, name = type_name.partition("/msg/")
        if not name:
            raise InputError(f"message type {type_name!r} is not of the form pkg/msg/Type")
        schema_name = f"{pkg}/msg/{name}"
        schema = self._schemas.get(schema_name)
        if schema is None:
            schema = Schema(id=len(self._schemas) + 1, encoding="ros2msg", name=schema_name,
                            data=message_definition(schema_name).encode())
            self._schemas[schema_name] = schema
            schema.write(self._pending)
        digest = type_hash(schema_name)
        qos = qos if qos is not None else qos_yaml()
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding="cdr", schema_id=schema.id,
                          metadata={"offered_qos_profiles": qos, "topic_type_hash": digest})
        self._channels[cid] = channel
        channel.write(self._pending)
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
        t.count += 1
        self._count += 1
        self._first_ns = log_ns if self._first_ns is None else min(self._first_ns, log_ns)
        self._last_ns = max(self._last_ns, log_ns)
        if self._chunk_messages == 0:
            self._chunk_start = self._chunk_end = log_ns
        self._chunk_start = min(self._chunk_start, log_ns)
        self._chunk_end = max(self._chunk_end, log_ns)
        index = self._chunk_index.setdefault(t.channel_id, MessageIndex(t.channel_id, []))
        index.records.append((log_ns, self._chunk.count))
        Message(channel_id=t.channel_id, log_time=log_ns, data=bytes(data),
                publish_time=int(publish_time_ns if publish_time_ns is not None else log_ns),
                sequence=t.count).write(self._chunk)
        self._chunk_messages += 1
        if (self._chunk.count >= self.chunk_size
                or time.monotonic() - self._last_flush >= self.flush_interval_s):
            self.flush()

    def flush(self) -> None:
        """Append the chunk in progress and rewrite the tail: the file is complete after this."""
        if self._chunk_messages == 0 and self._pending.count == 0 and self._tail_written:
            self._last_flush = time.monotonic()
            return  # nothing new: the file on disk is complete already
        body = RecordBuilder()
        body.write(self._pending.end())
        if self._chunk_messages:
            records = self._chunk.end()
            start = self._data_end + body.count
            Chunk(compression="", data=records, message_end_time=self._chunk_end,
                  message_start_time=self._chunk_start, uncompressed_crc=zlib.crc32(records),
                  uncompressed_size=len(records)).write(body)
            length = self._data_end + body.count - start
            offsets = {}
            index_start = body.count
            for cid, index in self._chunk_index.items():
                offsets[cid] = self._data_end + body.count
                index.write(body)
            self._chunk_indexes.append(ChunkIndex(
                chunk_length=length, chunk_start_offset=start, compression="",
                compressed_size=len(records), message_end_time=self._chunk_end,
                message_index_length=body.count - index_start, message_index_offsets=offsets,
                message_start_time=self._chunk_start, uncompressed_size=len(records)))
            self._new_chunk()
        data = body.end()
        tail = self._tail(self._data_end + len(data))
        os.pwrite(self._fd, data + tail, self._data_end)
        self._data_end += len(data)
        end = self._data_end + len(tail)
        if os.fstat(self._fd).st_size > end:
            os.ftruncate(self._fd, end)
        self._tail_written = True
        self._last_flush = time.monotonic()

    def _tail(self, data_end: int) -> bytes:
        """DataEnd, summary (schemas, channels, statistics, chunk and metadata indexes, summary
        offsets), footer and magic, for a data section ending at ``data_end``."""
        out = RecordBuilder()
        DataEnd(data_section_crc=0).write(out)
        summary_start = data_end + out.count
        summary = RecordBuilder()
        groups = []

        def group(opcode, records) -> None:
            first = summary.count
            for r in records:
                r.write(summary)
            if summary.count > first:
                groups.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + first,
                                            group_length=summary.count - first))

        counts = {t.channel_id: t.count for t in self._topics.values()}
        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [Statistics(
            attachment_count=0, channel_count=len(self._channels),
            channel_message_counts=counts, chunk_count=len(self._chunk_indexes),
            message_count=self._count, message_end_time=self._flushed_end(),
            message_start_time=self._flushed_start(), metadata_count=self._metadata_count,
            schema_count=len(self._schemas))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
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

    def _flushed_start(self) -> int:
        return min((c.message_start_time for c in self._chunk_indexes), default=0)

    def _flushed_end(self) -> int:
        return max((c.message_end_time for c in self._chunk_indexes), default=0)

    def close(self) -> None:
        """Flush, add the ``rosbag2`` metadata record and close the file."""
        if self._closed:
            return
        self.flush()
        meta = RecordBuilder()
        Metadata("rosbag2", {"serialized_metadata": self._metadata_yaml()}).write(meta)
        self._metadata_indexes.append(MetadataIndex(offset=self._data_end, length=meta.count,
                                                    name="rosbag2"))
        self._metadata_count += 1
        self._pending.write(meta.end())
        self.flush()
        os.close(self._fd)
        self._closed = True

    def _metadata_yaml(self) -> str:
        start = self._first_ns or 0
        duration = max(0, self._last_ns - start)
        topics = [{"topic_metadata": {"name": t.name, "type": t.type_name,
                                      "serialization_format": "cdr",
                                      "offered_qos_profiles": t.qos,
                                      "type_description_hash": t.type_hash},
                   "message_count": t.count} for t in self._topics.values()]
        info = {"rosbag2_bagfile_information": {
            "version": 9, "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count, "topics_with_message_count": topics,
            "compression_format": "", "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [{"path": self.path.name, "starting_time": {"nanoseconds_since_epoch": start},
                       "duration": {"nanoseconds": duration},
                       "message_count": self.message_count}],
            "custom_data": {}, "ros_distro": "jazzy"}}
        return yaml.safe_dump(info, sort_keys=False)

    def __enter__(self) -> "McapBagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
