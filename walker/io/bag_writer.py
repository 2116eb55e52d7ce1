"""A ROS 2 bag folder in MCAP storage that is a complete bag after every flush (SPEC 1 run log).

The folder is what `ros2 bag record -s mcap` leaves (rosbag2 metadata version 9):
`metadata.yaml` and `<folder>.mcap` with the `ros2` profile, `ros2msg` schemas and CDR
messages. Records are encoded by the official MCAP library (`mcap.records`); this module only
decides where they go, so that a process killed at any moment (SIGKILL, SIGTERM without a
handler, a power-cut aside) leaves a file that any MCAP or rosbag2 reader opens:

    magic Header | Chunk MessageIndex... | Chunk MessageIndex... | <- data end
                 | Metadata("rosbag2") DataEnd | Schema... Channel... Statistics ChunkIndex...
                 | MetadataIndex SummaryOffset... Footer magic          <- the tail

Between flushes, messages collect in a chunk in memory. A flush (`flush`, or a chunk reaching
about 1 MiB) writes `metadata.yaml` for the state after it (atomically, by rename), then
replaces the tail at the data end: it first zeroes the closing magic (so a half-written tail
never passes for a complete file), writes the new chunk, its message indexes and the new tail,
then the closing magic. So the file is either the complete bag of the last flush, or, if the
process died inside those writes, a file without its closing magic whose chunks up to the last
flush are intact (chunks carry a CRC): `walker.io.log_recover` rebuilds it. metadata.yaml is
written first so that it always lists every topic in the file (rosbags reads only the topics
it lists); its counts may then run ahead of the file, which recovery also repairs.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from walker.errors import WalkerError
from walker.optional import optional_import

MCAP_MAGIC = b"\x89MCAP0\r\n"
ROSBAG2_VERSION = 9
MAX_CHUNK_BYTES = 1 << 20
"""A chunk is written once its records reach this size (bytes, uncompressed), flush or not."""

# The one record packed here rather than by `mcap.records`: a Message is written ~1000 times a
# second (opcode, record length, channel id, sequence, log time, publish time, then the data).
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
_OP_MESSAGE = 0x05

_INFINITE = {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE, as rosbag2 stores it

QOS_LATCHED: tuple[dict[str, Any], ...] = ({
    "history": "keep_last", "depth": 1, "reliability": "reliable",
    "durability": "transient_local", "deadline": dict(_INFINITE), "lifespan": dict(_INFINITE),
    "liveliness": "automatic", "liveliness_lease_duration": dict(_INFINITE),
    "avoid_ros_namespace_conventions": False,
},)
"""Offered QoS of a latched topic (`/map`), in the rosbag2 v9 metadata form: a late subscriber
of `ros2 bag play` still gets the last message."""


def import_mcap() -> tuple[Any, Any]:
    """The `mcap.records` and `mcap.data_stream` modules (optional: the `ros` extra)."""
    records, data_stream = (
        optional_import(module, package="mcap", needed_for="writing a run log", extra="ros")
        for module in ("mcap.records", "mcap.data_stream"))
    return records, data_stream


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: its name, ROS 2 type and what rosbag2 stores about it.

    Attributes:
        name: topic name, e.g. "/odom".
        msgtype: "package/msg/Type".
        msgdef: the message definition with its dependencies (rosbag2's `ros2msg` schema text,
            as `rosbags` `Typestore.generate_msgdef(msgtype, ros_version=2)` makes it).
        type_hash: the RIHS01 type hash ("" when unknown).
        qos: offered QoS profiles in the rosbag2 v9 metadata form (see `QOS_LATCHED`).
        schema_encoding: "ros2msg" or "ros2idl".
    """

    name: str
    msgtype: str
    msgdef: str
    type_hash: str = ""
    qos: tuple[dict[str, Any], ...] = field(default=())
    schema_encoding: str = "ros2msg"


def qos_text(qos: Sequence[Mapping[str, Any]]) -> str:
    """The offered QoS profiles as rosbag2 stores them in an MCAP channel's metadata (YAML)."""
    if not qos:
        return "[]"
    return yaml.safe_dump([dict(q) for q in qos], sort_keys=False, default_flow_style=False).strip()


def bag_metadata(mcap_name: str, topics: Sequence[tuple[BagTopic, int]], start_ns: int,
                 end_ns: int, custom_data: Mapping[str, str]) -> dict[str, Any]:
    """The `rosbag2_bagfile_information` of `metadata.yaml` (version 9, MCAP storage).

    Args:
        mcap_name: the storage file's name inside the folder.
        topics: each topic with its message count.
        start_ns, end_ns: bag (log) times of the first and the last message, ns.
        custom_data: rosbag2's free key/value strings.
    """
    count = sum(n for _, n in topics)
    duration = max(0, end_ns - start_ns) if count else 0
    start = start_ns if count else 0
    return {
        "version": ROSBAG2_VERSION,
        "storage_identifier": "mcap",
        "relative_file_paths": [mcap_name],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.msgtype, "serialization_format": "cdr",
                                "offered_qos_profiles": [dict(q) for q in t.qos],
                                "type_description_hash": t.type_hash},
             "message_count": n}
            for t, n in topics],
        "compression_format": "",
        "compression_mode": "",
        "files": [{"path": mcap_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": dict(custom_data),
        "ros_distro": "walker",
    }


_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def metadata_text(info: Mapping[str, Any]) -> str:
    """The `rosbag2_bagfile_information` mapping as YAML (block style, keys in order)."""
    return yaml.dump(dict(info), Dumper=_DUMPER, sort_keys=False, default_flow_style=False)


def write_metadata_yaml(folder: Path, info_text: str) -> None:
    """Replace `folder/metadata.yaml` atomically (a reader sees the old or the new file)."""
    body = "rosbag2_bagfile_information:\n" + "".join(
        f"  {line}" if line.strip() else line for line in info_text.splitlines(keepends=True))
    tmp = folder / "metadata.yaml.tmp"
    tmp.write_text(body, encoding="utf-8")
    os.replace(tmp, folder / "metadata.yaml")


class BagWriter:
    """Writes one rosbag2 folder (MCAP storage), a complete bag after every `flush`.

    Not thread-safe: one thread writes (the run log's writer thread).

    Args:
        folder: the bag folder; created, with its parents; it must not exist.
        library: the MCAP header's writer name.
        custom_data: rosbag2 `custom_data` (strings); `set_custom_data` changes it later.

    Raises:
        WalkerError: mcap is missing, or the folder cannot be created.
        OSError: writing failed (a full disk).
    """

    def __init__(self, folder: Path, *, library: str,
                 custom_data: Mapping[str, str] | None = None) -> None:
        self._rec, data_stream = import_mcap()
        self._Builder = data_stream.RecordBuilder
        self.folder = Path(folder)
        self.mcap_path = self.folder / f"{self.folder.name}.mcap"
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self.folder.mkdir(parents=True)
        self._fd: int | None = os.open(self.mcap_path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        head = self._Builder()
        self._rec.Header(profile="ros2", library=library).write(head)
        start = MCAP_MAGIC + head.end()
        self._pwrite(start, 0)
        self._data_end = self._file_end = len(start)
        self._topics: list[BagTopic] = []  # by channel id - 1
        self._schema_ids: dict[str, int] = {}
        # What the file holds (summary) ...
        self._summary_schemas = bytearray()
        self._summary_channels = bytearray()
        self._chunk_indexes = bytearray()
        self._n_schemas = self._n_channels = self._n_chunks = 0
        self._counts: dict[int, int] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        # ... and the chunk being filled (its records, uncompressed).
        self._chunk = bytearray()
        self._chunk_schemas: list[Any] = []
        self._chunk_channels: list[Any] = []
        self._chunk_index: dict[int, list[tuple[int, int]]] = {}
        self._chunk_counts: dict[int, int] = {}
        self._chunk_start = self._chunk_end = 0
        self._seal(b"")

    # ---- topics and messages ----------------------------------------------------------------
    @property
    def topics(self) -> list[BagTopic]:
        """Topics added so far, by channel id - 1."""
        return list(self._topics)

    def counts(self) -> dict[str, int]:
        """Messages in the file (flushed), per topic."""
        return {self._topics[cid - 1].name: n for cid, n in self._counts.items()}

    def add_topic(self, topic: BagTopic) -> int:
        """Register a topic; returns its channel id for `write`."""
        rec = self._rec
        schema_id = self._schema_ids.get(topic.msgtype)
        if schema_id is None:
            schema_id = len(self._schema_ids) + 1
            self._schema_ids[topic.msgtype] = schema_id
            schema = rec.Schema(id=schema_id, data=topic.msgdef.encode(),
                                encoding=topic.schema_encoding, name=topic.msgtype)
            self._chunk += self._encode(schema)
            self._chunk_schemas.append(schema)
        self._topics.append(topic)
        channel_id = len(self._topics)
        metadata = {"offered_qos_profiles": qos_text(topic.qos)}
        if topic.type_hash:
            metadata["topic_type_hash"] = topic.type_hash
        channel = rec.Channel(id=channel_id, topic=topic.name, message_encoding="cdr",
                              metadata=metadata, schema_id=schema_id)
        self._chunk += self._encode(channel)
        self._chunk_channels.append(channel)
        return channel_id

    def _encode(self, *records: Any) -> bytes:
        out = self._Builder()
        for record in records:
            record.write(out)
        return bytes(out.end())

    def write(self, channel_id: int, log_time_ns: int, data: bytes | memoryview) -> None:
        """Add one CDR message at bag time `log_time_ns` (also its publish time)."""
        if not self._chunk_counts:
            self._chunk_start = self._chunk_end = log_time_ns
        else:
            self._chunk_start = min(self._chunk_start, log_time_ns)
            self._chunk_end = max(self._chunk_end, log_time_ns)
        chunk = self._chunk
        self._chunk_index.setdefault(channel_id, []).append((log_time_ns, len(chunk)))
        self._chunk_counts[channel_id] = self._chunk_counts.get(channel_id, 0) + 1
        chunk += _MESSAGE_HEAD.pack(_OP_MESSAGE, 22 + len(data), channel_id, 0, log_time_ns,
                                    log_time_ns)
        chunk += data
        if len(chunk) >= MAX_CHUNK_BYTES:
            self.flush()

    def set_custom_data(self, key: str, value: str) -> None:
        """Set one rosbag2 `custom_data` entry (written with the next flush)."""
        self.custom_data[key] = str(value)

    # ---- flushing -----------------------------------------------------------------------------
    def flush(self) -> None:
        """Write the pending chunk and a new tail: the folder is then a complete bag.

        If writing fails (a full disk: OSError), the file stays the complete bag of the last
        flush and the pending chunk's messages are dropped; its topics stay registered.
        """
        if self._fd is None:
            raise WalkerError(f"{self.folder}: bag is closed")
        if not self._chunk_counts:
            return
        rec = self._rec
        data = bytes(self._chunk)
        body = self._Builder()
        rec.Chunk(compression="", data=data, message_end_time=self._chunk_end,
                  message_start_time=self._chunk_start, uncompressed_crc=zlib.crc32(data),
                  uncompressed_size=len(data)).write(body)
        chunk_length = body.count
        offsets: dict[int, int] = {}
        for cid, entries in self._chunk_index.items():
            offsets[cid] = self._data_end + body.count
            rec.MessageIndex(channel_id=cid, records=entries).write(body)
        index = rec.ChunkIndex(
            chunk_length=chunk_length, chunk_start_offset=self._data_end, compression="",
            compressed_size=len(data), message_end_time=self._chunk_end,
            message_index_length=body.count - chunk_length, message_index_offsets=offsets,
            message_start_time=self._chunk_start, uncompressed_size=len(data))
        schemas, channels = self._chunk_schemas, self._chunk_channels
        saved = (len(self._summary_schemas), len(self._summary_channels),
                 len(self._chunk_indexes), self._n_schemas, self._n_channels, self._n_chunks,
                 dict(self._counts), self._start_ns, self._end_ns)
        # The summary as it is once this chunk is in the file.
        self._summary_schemas += self._encode(*schemas)  # the summary repeats them all
        self._summary_channels += self._encode(*channels)
        self._chunk_indexes += self._encode(index)
        self._n_schemas += len(schemas)
        self._n_channels += len(channels)
        self._n_chunks += 1
        for cid, n in self._chunk_counts.items():
            self._counts[cid] = self._counts.get(cid, 0) + n
        self._start_ns = self._chunk_start if self._start_ns is None else min(
            self._start_ns, self._chunk_start)
        self._end_ns = max(self._end_ns, self._chunk_end)
        self._chunk, self._chunk_schemas, self._chunk_channels = bytearray(), [], []
        self._chunk_index, self._chunk_counts = {}, {}
        try:
            self._seal(body.end())
        except BaseException:
            (n_schemas, n_channels, n_indexes, self._n_schemas, self._n_channels,
             self._n_chunks, self._counts, self._start_ns, self._end_ns) = saved
            del self._summary_schemas[n_schemas:]
            del self._summary_channels[n_channels:]
            del self._chunk_indexes[n_indexes:]
            # The next chunk declares these topics again; their messages here are lost.
            self._chunk += self._encode(*schemas, *channels)
            self._chunk_schemas, self._chunk_channels = schemas, channels
            raise

    def close(self) -> None:
        """Flush and close the file; safe to call twice."""
        if self._fd is None:
            return
        try:
            if self._chunk_counts:
                self.flush()
            else:
                self._seal(b"")  # custom_data may have changed
        finally:
            fd, self._fd = self._fd, None
            os.close(fd)

    def _info(self) -> dict[str, Any]:
        topics = [(self._topics[cid - 1], n) for cid, n in sorted(self._counts.items())]
        return bag_metadata(self.mcap_path.name, topics, self._start_ns or 0, self._end_ns,
                            self.custom_data)

    def _seal(self, body: bytes) -> None:
        """metadata.yaml, then `body` (chunk and indexes) and a new tail at the data end."""
        info_text = metadata_text(self._info())
        write_metadata_yaml(self.folder, info_text)
        tail = self._tail(self._data_end + len(body), info_text)
        new_end = self._data_end + len(body) + len(tail) + len(MCAP_MAGIC)
        if self._file_end > self._data_end:  # unseal first: see the module docstring
            self._pwrite(bytes(len(MCAP_MAGIC)), self._file_end - len(MCAP_MAGIC))
        self._pwrite(body + tail, self._data_end)
        self._pwrite(MCAP_MAGIC, new_end - len(MCAP_MAGIC))
        if new_end < self._file_end:
            os.ftruncate(self._require_fd(), new_end)
        self._data_end += len(body)
        self._file_end = new_end

    def _tail(self, start: int, info_text: str) -> bytes:
        """Metadata, DataEnd, summary, summary offsets and footer for a data end at `start`
        (everything but the closing magic)."""
        rec = self._rec
        out = self._Builder()
        rec.Metadata(name="rosbag2", metadata={"serialized_metadata": info_text}).write(out)
        metadata_length = out.count
        rec.DataEnd(data_section_crc=0).write(out)
        summary_start = start + out.count
        groups: list[tuple[int, int, int]] = []  # opcode, start, length

        def group(opcode: int, data: bytes | bytearray) -> None:
            if data:
                groups.append((opcode, start + out.count, len(data)))
                out.write(bytes(data))

        group(0x03, self._summary_schemas)
        group(0x04, self._summary_channels)
        stats = self._Builder()
        rec.Statistics(attachment_count=0, channel_count=self._n_channels,
                       channel_message_counts=dict(sorted(self._counts.items())),
                       chunk_count=self._n_chunks, message_count=sum(self._counts.values()),
                       message_end_time=self._end_ns, message_start_time=self._start_ns or 0,
                       metadata_count=1, schema_count=self._n_schemas).write(stats)
        group(0x0B, stats.end())
        group(0x08, self._chunk_indexes)
        meta_index = self._Builder()
        rec.MetadataIndex(offset=start, length=metadata_length, name="rosbag2").write(meta_index)
        group(0x0D, meta_index.end())
        summary_offset_start = start + out.count
        for opcode, gstart, glength in groups:
            rec.SummaryOffset(group_opcode=opcode, group_start=gstart,
                              group_length=glength).write(out)
        # The footer's CRC covers the summary and the footer's fields before it.
        footer = self._Builder()
        rec.Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                   summary_crc=0).write(footer)
        footer_fields = footer.end()[:-4]
        data = out.end()
        summary = data[summary_start - start:]
        crc = zlib.crc32(footer_fields, zlib.crc32(summary))
        return data + footer_fields + crc.to_bytes(4, "little")

    def _require_fd(self) -> int:
        if self._fd is None:
            raise WalkerError(f"{self.folder}: bag is closed")
        return self._fd

    def _pwrite(self, data: bytes, offset: int) -> None:
        fd = self._require_fd()
        view = memoryview(data)
        while view:
            n = os.pwrite(fd, view, offset)
            view, offset = view[n:], offset + n
