"""Repair a run log left by a writer that died (SPEC 1 run log; `walker log recover`).

A run log is a complete bag after every flush (`walker.io.bag_writer`), so a process killed
between flushes leaves nothing to repair. Two things can still need it, as `ros2 bag reindex`
repairs a rosbag2 folder:

- a kill inside a flush: `metadata.yaml` already describes the flush but the MCAP file is the
  previous complete one ("reindexed": metadata.yaml is rewritten from the file's index), or
  the file lost its closing magic ("rebuilt");
- a file without summary and footer, as earlier walker versions (and other writers) leave
  after a kill, with or without `metadata.yaml` ("rebuilt").

Rebuilding reads the file from the start and keeps every complete chunk whose CRC checks (and
any unchunked message) up to the first damaged or missing record; it writes them as a new
bag beside the folder and swaps it in only once it is complete.
"""

from __future__ import annotations

import io
import os
import shutil
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Literal

import yaml

from walker.errors import WalkerError
from walker.io.bag_writer import (
    MCAP_MAGIC,
    BagTopic,
    BagWriter,
    bag_metadata,
    import_mcap,
    metadata_text,
    write_metadata_yaml,
)
from walker.optional import optional_import

_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_METADATA, _OP_DATA_END = 0x06, 0x07, 0x0C, 0x0F
_FOOTER_BYTES = 1 + 8 + 20  # opcode, length, summary_start, summary_offset_start, crc


@dataclass(frozen=True)
class Recovery:
    """What `recover_run_log` found and did.

    Attributes:
        path: the run log folder.
        action: "complete" (nothing to do), "reindexed" (metadata.yaml rewritten from the
            MCAP file's index) or "rebuilt" (a new MCAP file from its complete chunks).
        message_count: messages in the bag now.
        topics: messages per topic.
        bytes_dropped: bytes of the old file after the last complete chunk (its unfinished
            tail), not kept; 0 unless rebuilt.
    """

    path: Path
    action: Literal["complete", "reindexed", "rebuilt"]
    message_count: int
    topics: dict[str, int] = field(default_factory=dict)
    bytes_dropped: int = 0


def recover_run_log(directory: str | Path) -> Recovery:
    """Make a run log folder a complete ROS 2 bag again (see the module docstring).

    Args:
        directory: the run log folder (`metadata.yaml` and one `.mcap` file).

    Returns:
        What was found and done.

    Raises:
        WalkerError: mcap is missing, the folder is not a run log (no folder, no or several
            `.mcap` files, not an MCAP file), or it cannot be rewritten.
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise WalkerError(f"{folder}: no such folder")
    mcaps = sorted(folder.glob("*.mcap"))
    if not mcaps:
        raise WalkerError(f"{folder}: no .mcap file; a run log folder holds metadata.yaml and "
                          f"{folder.name}.mcap")
    if len(mcaps) > 1:
        raise WalkerError(f"{folder}: {len(mcaps)} .mcap files; a run log has one")
    path = mcaps[0]
    try:
        with path.open("rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise WalkerError(f"{path}: not an MCAP file (wrong magic)")
            indexed = _read_index(f)
        if indexed is not None:
            topics, start_ns, end_ns, custom = indexed
            counts = {t.name: n for t, n in topics}
            if _metadata_matches(folder, path.name, topics):
                return Recovery(folder, "complete", sum(counts.values()), counts)
            write_metadata_yaml(folder, metadata_text(
                bag_metadata(path.name, topics, start_ns, end_ns, custom)))
            return Recovery(folder, "reindexed", sum(counts.values()), counts)
        return _rebuild(folder, path)
    except OSError as exc:
        raise WalkerError(f"{folder}: cannot recover the run log: {exc}") from None


# ---- a complete file: its index --------------------------------------------------------------

def _topic(channel: Any, schema: Any) -> BagTopic:
    meta = dict(channel.metadata)
    try:
        qos = yaml.safe_load(meta.get("offered_qos_profiles", "") or "[]") or []
    except yaml.YAMLError:
        qos = []
    return BagTopic(name=channel.topic, msgtype=schema.name,
                    msgdef=bytes(schema.data).decode("utf-8", errors="replace"),
                    type_hash=meta.get("topic_type_hash", ""),
                    qos=tuple(q for q in qos if isinstance(q, dict)),
                    schema_encoding=schema.encoding or "ros2msg")


def _custom_data(serialized: str) -> dict[str, str]:
    """rosbag2 custom_data from the YAML of an MCAP "rosbag2" metadata record."""
    try:
        info = yaml.safe_load(serialized)
    except yaml.YAMLError:
        return {}
    if isinstance(info, dict) and "rosbag2_bagfile_information" in info:
        info = info["rosbag2_bagfile_information"]
    custom = info.get("custom_data") if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _read_index(f: BinaryIO) -> tuple[list[tuple[BagTopic, int]], int, int,
                                      dict[str, str]] | None:
    """Topics with counts, first and last bag time and custom_data of a complete file (closing
    magic, footer, summary with statistics, footer CRC); None if it is not complete."""
    reader_mod = optional_import("mcap.reader", package="mcap", needed_for="recovering a run "
                                 "log", extra="ros")
    records, data_stream = import_mcap()
    size = f.seek(0, os.SEEK_END)
    if size < len(MCAP_MAGIC) * 2 + _FOOTER_BYTES:
        return None
    f.seek(size - len(MCAP_MAGIC) - _FOOTER_BYTES)
    footer = f.read(_FOOTER_BYTES + len(MCAP_MAGIC))
    if footer[-len(MCAP_MAGIC):] != MCAP_MAGIC or footer[0] != _OP_FOOTER or \
            int.from_bytes(footer[1:9], "little") != 20:
        return None
    summary_start = int.from_bytes(footer[9:17], "little")
    crc = int.from_bytes(footer[25:29], "little")
    footer_at = size - len(MCAP_MAGIC) - _FOOTER_BYTES
    if not len(MCAP_MAGIC) < summary_start <= footer_at:
        return None
    if crc:
        f.seek(summary_start)
        summary_bytes = f.read(footer_at - summary_start)
        if zlib.crc32(footer[:25], zlib.crc32(summary_bytes)) != crc:
            return None
    try:
        f.seek(0)
        summary = reader_mod.make_reader(f).get_summary()
    except Exception:  # noqa: BLE001 - any damage means "not complete"; it is then rebuilt
        return None
    if summary is None or summary.statistics is None:
        return None
    if any(c.chunk_start_offset + c.chunk_length > summary_start
           for c in summary.chunk_indexes):
        return None
    stats = summary.statistics
    topics = []
    for cid, channel in sorted(summary.channels.items()):
        schema = summary.schemas.get(channel.schema_id)
        if schema is not None:
            topics.append((_topic(channel, schema), int(stats.channel_message_counts.get(cid, 0))))
    custom: dict[str, str] = {}
    for index in summary.metadata_indexes:
        if index.name == "rosbag2":
            f.seek(index.offset + 9)
            record = records.Metadata.read(data_stream.ReadDataStream(
                io.BytesIO(f.read(index.length - 9))))
            custom = _custom_data(record.metadata.get("serialized_metadata", ""))
    return topics, int(stats.message_start_time), int(stats.message_end_time), custom


def _metadata_matches(folder: Path, mcap_name: str, topics: list[tuple[BagTopic, int]]) -> bool:
    """metadata.yaml names this file and lists its topics, types and counts."""
    try:
        meta = yaml.safe_load((folder / "metadata.yaml").read_text(encoding="utf-8"))
        info = meta["rosbag2_bagfile_information"]
        listed = {(t["topic_metadata"]["name"], t["topic_metadata"]["type"], t["message_count"])
                  for t in info["topics_with_message_count"]}
        return (info["storage_identifier"] == "mcap" and int(info["version"]) <= 9
                and [Path(p).name for p in info["relative_file_paths"]] == [mcap_name]
                and info["message_count"] == sum(n for _, n in topics)
                and listed == {(t.name, t.msgtype, n) for t, n in topics})
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError):
        return False


# ---- a damaged file: its complete chunks -------------------------------------------------------

def _records(f: BinaryIO, size: int) -> Iterator[tuple[int, int, int]]:
    """(opcode, offset, end) of each complete top-level record after the magic, up to the data
    end, the footer or the first record that runs past the end of the file."""
    pos = len(MCAP_MAGIC)
    while pos + 9 <= size:
        f.seek(pos)
        head = f.read(9)
        opcode, length = head[0], int.from_bytes(head[1:9], "little")
        end = pos + 9 + length
        if opcode in (0, _OP_DATA_END, _OP_FOOTER) or end > size:
            return
        yield opcode, pos, end
        pos = end


def _rebuild(folder: Path, path: Path) -> Recovery:
    records, data_stream = import_mcap()
    stream_reader = optional_import("mcap.stream_reader", package="mcap",
                                    needed_for="recovering a run log", extra="ros")
    work = folder.parent / f".{folder.name}.recovering"
    if work.exists():
        shutil.rmtree(work)
    work.mkdir()
    try:
        rebuilt = work / folder.name
        bag = BagWriter(rebuilt, library="walker log recover")
        schemas: dict[int, Any] = {}
        channels: dict[int, int] = {}  # old channel id -> new
        kept_end = len(MCAP_MAGIC)

        def take(record: Any) -> None:
            if isinstance(record, records.Schema):
                schemas[record.id] = record
            elif isinstance(record, records.Channel):
                schema = schemas.get(record.schema_id)
                if record.id not in channels and schema is not None:
                    channels[record.id] = bag.add_topic(_topic(record, schema))
            elif isinstance(record, records.Message) and record.channel_id in channels:
                bag.write(channels[record.channel_id], record.log_time, bytes(record.data))

        size = path.stat().st_size
        with path.open("rb") as f:
            for opcode, start, end in _records(f, size):
                if opcode not in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK,
                                  _OP_MESSAGE_INDEX, _OP_METADATA, _OP_HEADER):
                    continue
                f.seek(start + 9)
                body = data_stream.ReadDataStream(io.BytesIO(f.read(end - start - 9)))
                try:
                    if opcode == _OP_CHUNK:
                        chunk = records.Chunk.read(body)
                        if len(chunk.data) != end - start - 9 - 40 - len(chunk.compression):
                            break
                        found = stream_reader.breakup_chunk(chunk, validate_crc=True)
                    elif opcode == _OP_SCHEMA:
                        found = [records.Schema.read(body)]
                    elif opcode == _OP_CHANNEL:
                        found = [records.Channel.read(body)]
                    elif opcode == _OP_MESSAGE:
                        found = [records.Message.read(body, end - start - 9)]
                    elif opcode == _OP_METADATA:
                        meta = records.Metadata.read(body)
                        if meta.name == "rosbag2":
                            bag.custom_data.update(_custom_data(
                                meta.metadata.get("serialized_metadata", "")))
                        continue
                    else:  # header, message indexes: nothing to keep, but not damage either
                        if opcode == _OP_MESSAGE_INDEX:
                            kept_end = end
                        continue
                except Exception:  # noqa: BLE001 - a record that does not parse ends the data
                    break
                for record in found:
                    take(record)
                kept_end = end
        bag.set_custom_data("walker.recovered", "rebuilt")
        bag.close()
        counts = bag.counts()
        damaged = work / "damaged"
        folder.rename(damaged)
        try:
            rebuilt.rename(folder)
        except OSError:
            damaged.rename(folder)  # never leave the user without the original
            raise
    except OSError as exc:
        raise WalkerError(f"{folder}: cannot recover the run log: {exc}") from None
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return Recovery(folder, "rebuilt", sum(counts.values()), counts,
                    bytes_dropped=max(0, size - kept_end))
