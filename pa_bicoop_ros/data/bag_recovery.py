"""Rebuilding a bag whose recorder died (SIGKILL, OOM kill, power cut): `pa-bicoop bag recover`.

What a killed recorder leaves is an MCAP data section without its summary and footer, no
metadata.yaml, and an episode sidecar written at the start. Recovery keeps every complete chunk
(each is checked: it decompresses, its size and checksum match), cuts the file after the last
one, regenerates the message indexes of a chunk whose indexes were cut off, appends the summary
and footer, and writes metadata.yaml from the file's own channels (their QoS and type hash
travel in the channel metadata) with the episode's metadata in custom_data and `recovered`.
The episode sidecar is marked `recovered: true`. A chunk cut off mid-write is the only loss:
with data/mcap_storage.py's flushing, at most the last fraction of a second.

This is rosbag2's `ros2 bag reindex` for MCAP, plus the truncation a crash needs.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import yaml
from rosbags.typesys import Stores, get_typestore

from pa_bicoop_ros.data import mcap_file
from pa_bicoop_ros.data.episodes import EpisodeMetadata, episode_number, metadata_path
from pa_bicoop_ros.data.mcap_file import Channel, ChunkIndex, McapFormatError, Op, Schema
from pa_bicoop_ros.data.mcap_storage import QOS_KEY, TYPE_HASH_KEY
from pa_bicoop_ros.errors import InputError

BAG_METADATA = "metadata.yaml"


class RecoveryError(InputError):
    """A bag that cannot be recovered (not MCAP, no header, not found), with the reason."""


@dataclass
class RecoveryReport:
    bag: Path
    messages: dict[str, int] = field(default_factory=dict)  # topic -> messages kept
    chunks: int = 0
    bytes_cut: int = 0  # the damaged tail removed from the file
    stopped: str = ""  # why the scan ended before the end of the file ("" when it reached it)

    def summary(self) -> str:
        kept = ", ".join(f"{topic} {count}" for topic, count in self.messages.items()) or "no messages"
        cut = f"; cut {self.bytes_cut} damaged bytes at the end ({self.stopped})" if self.bytes_cut else ""
        return f"recovered {self.bag}: {kept} in {self.chunks} chunks{cut}"


def is_unfinished(bag: Path) -> bool:
    """A bag folder whose writer never finished: storage files but no metadata.yaml."""
    return bag.is_dir() and not (bag / BAG_METADATA).exists() and any(bag.glob("*.mcap"))


def unfinished_bags(directory: Path) -> list[Path]:
    """The unfinished bags in `directory` (a folder of episodes) or `directory` itself."""
    if is_unfinished(directory):
        return [directory]
    if not directory.is_dir():
        return []
    return sorted(entry for entry in directory.iterdir() if is_unfinished(entry))


def recover_bag(bag: str | Path) -> RecoveryReport:
    """Make an unfinished MCAP bag complete and readable; what was on disk is kept."""
    bag = Path(bag)
    if (bag / BAG_METADATA).exists():
        raise RecoveryError(f"{bag} already has its {BAG_METADATA}: it is complete, nothing to recover")
    files = sorted(bag.glob("*.mcap"))
    if len(files) != 1:
        found = "no .mcap file" if not files else f"{len(files)} .mcap files"
        hint = " (sqlite3 bags cannot be recovered)" if any(bag.glob("*.db3")) else ""
        raise RecoveryError(f"{bag}: expected one MCAP file, found {found}{hint}")
    report = RecoveryReport(bag)
    with files[0].open("r+b") as file:
        schemas, channels, chunks = _repair(file, report)
    episode = _episode_metadata(bag)
    counts = _channel_counts(chunks)
    report.messages = {channel.topic: counts.get(channel.id, 0) for channel in channels}
    if episode is not None:
        episode.recovered = True
        episode.message_counts = dict(report.messages)
        if chunks:
            episode.end_time_ns = max(chunk.end_time for chunk in chunks)
    metadata = _bag_metadata(files[0].name, schemas, channels, chunks, episode)
    with files[0].open("r+b") as file:
        _finish(file, schemas, channels, chunks, metadata)
    temporary = bag / (BAG_METADATA + ".tmp")
    temporary.write_text(yaml.safe_dump({"rosbag2_bagfile_information": metadata}, sort_keys=False))
    temporary.replace(bag / BAG_METADATA)
    if episode is not None:
        episode.write(metadata_path(bag))
    return report


def _repair(file: BinaryIO, report: RecoveryReport) -> tuple[list[Schema], list[Channel], list[ChunkIndex]]:
    """Scan the data section, cut the file after its last intact record, index a chunk whose indexes
    were cut off; the schemas, channels and chunk indexes of what is kept."""
    size = os.fstat(file.fileno()).st_size
    file.seek(0)
    if file.read(len(mcap_file.MAGIC)) != mcap_file.MAGIC:
        raise RecoveryError(f"{file.name} is not an MCAP file (no MCAP magic at its start)")
    header = mcap_file.read_record(file, len(mcap_file.MAGIC), size)
    if header is None or header[0] != Op.HEADER:
        raise RecoveryError(f"{file.name}: the MCAP header is missing or cut off, no data to recover")
    offset = len(mcap_file.MAGIC) + mcap_file.record_length(header[1])
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    chunks: list[ChunkIndex] = []
    unindexed: tuple[int, int, mcap_file.ChunkContents, dict] | None = None
    stopped = ""
    while True:
        found = mcap_file.read_record(file, offset, size)
        if found is None:
            stopped = "a record cut off" if offset < size else ""
            break
        op, body = found
        end = offset + mcap_file.record_length(body)
        try:
            if op == Op.SCHEMA:
                schema = mcap_file.parse_schema(body)
                schemas[schema.id] = schema
            elif op == Op.CHANNEL:
                channel = mcap_file.parse_channel(body)
                channels[channel.id] = channel
            elif op == Op.CHUNK:
                contents = mcap_file.parse_chunk(body)
                entries = _index_chunk(contents.records, schemas, channels)
                index_offsets, index_end = _following_indexes(file, end, size, set(entries))
                if index_offsets is None:  # the writer died between the chunk and its indexes
                    unindexed = (offset, end - offset, contents, entries)
                    offset = end
                    stopped = "a chunk's message indexes cut off"
                    break
                chunks.append(ChunkIndex(contents.start_time, contents.end_time, offset, end - offset, index_offsets,
                                         index_end - end, contents.compression, contents.compressed_size,
                                         len(contents.records),
                                         {key: len(value) for key, value in entries.items()}))
                end = index_end
            elif op != Op.MESSAGE_INDEX:  # metadata, data end, summary: the data section is over
                stopped = f"record {op:#04x}" if op not in (Op.METADATA, Op.DATA_END) else ""
                break
        except McapFormatError as error:
            stopped = f"a damaged record at byte {offset}: {error}"
            break
        offset = end
    report.bytes_cut = size - offset
    report.stopped = stopped
    file.truncate(offset)
    if unindexed is not None:
        chunk_offset, chunk_length, contents, entries = unindexed
        indexes = b"".join(mcap_file.message_index_record(key, value) for key, value in entries.items())
        offsets, position = {}, offset
        for key, value in entries.items():
            offsets[key] = position
            position += len(mcap_file.message_index_record(key, value))
        file.seek(offset)
        file.write(indexes)
        chunks.append(ChunkIndex(contents.start_time, contents.end_time, chunk_offset, chunk_length, offsets,
                                 len(indexes), contents.compression, contents.compressed_size, len(contents.records),
                                 {key: len(value) for key, value in entries.items()}))
    report.chunks = len(chunks)
    return sorted(schemas.values(), key=lambda s: s.id), sorted(channels.values(), key=lambda c: c.id), chunks


def _index_chunk(records: bytes, schemas: dict[int, Schema], channels: dict[int, Channel]) -> dict:
    """channel -> [(log time, offset)] of a chunk's messages; schemas and channels inside it are kept."""
    entries: dict[int, list[tuple[int, int]]] = {}
    for op, offset, body in mcap_file.iter_records(records):
        if op == Op.MESSAGE:
            channel_id, log_time = mcap_file.parse_message(body)
            entries.setdefault(channel_id, []).append((log_time, offset))
        elif op == Op.SCHEMA:
            schema = mcap_file.parse_schema(bytes(body))
            schemas[schema.id] = schema
        elif op == Op.CHANNEL:
            channel = mcap_file.parse_channel(bytes(body))
            channels[channel.id] = channel
    return entries


def _following_indexes(file: BinaryIO, offset: int, size: int, channels: set[int]) -> tuple[dict | None, int]:
    """The message index records after a chunk: ({channel: offset}, their end), (None, offset) if cut off."""
    offsets: dict[int, int] = {}
    while set(offsets) != channels:
        found = mcap_file.read_record(file, offset, size)
        if found is None or found[0] != Op.MESSAGE_INDEX:
            return None, offset
        channel_id, _ = mcap_file.parse_message_index(found[1])
        offsets[channel_id] = offset
        offset += mcap_file.record_length(found[1])
    return offsets, offset


def _finish(file: BinaryIO, schemas, channels, chunks, metadata: dict) -> None:
    """Append rosbag2's metadata record, the summary and the footer; fsync."""
    end = file.seek(0, os.SEEK_END)
    serialized = yaml.safe_dump(metadata, sort_keys=False)
    record = mcap_file.metadata_record("rosbag2", {"serialized_metadata": serialized})
    summary = mcap_file.summary_and_footer(end + len(record), schemas, channels, chunks,
                                           [(end, len(record), "rosbag2")])
    file.write(record + summary)
    file.flush()
    os.fsync(file.fileno())


def _channel_counts(chunks: list[ChunkIndex]) -> dict[int, int]:
    counts: dict[int, int] = {}
    for chunk in chunks:
        for channel_id, count in chunk.channel_counts.items():
            counts[channel_id] = counts.get(channel_id, 0) + count
    return counts


def _episode_metadata(bag: Path) -> EpisodeMetadata | None:
    """The episode sidecar of a recorder episode (a fresh one if it was lost), None for other bags."""
    path = metadata_path(bag)
    if path.exists():
        return EpisodeMetadata.read(path)
    return EpisodeMetadata() if episode_number(bag.name) is not None else None


def _bag_metadata(file_name: str, schemas: list[Schema], channels: list[Channel], chunks: list[ChunkIndex],
                  episode: EpisodeMetadata | None) -> dict:
    """rosbag2's bag information (version 9), as rosbags' Writer writes it, from the file's contents."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    types = {schema.id: schema.name for schema in schemas}
    counts = _channel_counts(chunks)
    start = min((chunk.start_time for chunk in chunks), default=0)
    duration = max((chunk.end_time for chunk in chunks), default=0) - start if chunks else 0
    total = sum(counts.values())
    topics = []
    for channel in channels:
        msgtype = types.get(channel.schema_id, "")
        type_hash = channel.metadata.get(TYPE_HASH_KEY) or (
            typestore.hash_rihs01(msgtype) if msgtype in typestore.fieldtypes else "")
        topics.append({
            "topic_metadata": {
                "name": channel.topic, "type": msgtype, "serialization_format": channel.message_encoding,
                "offered_qos_profiles": yaml.safe_load(channel.metadata.get(QOS_KEY) or "[]") or [],
                "type_description_hash": type_hash,
            },
            "message_count": counts.get(channel.id, 0),
        })
    custom = episode.custom_data() if episode is not None else {"recovered": "true"}
    return {
        "version": 9, "storage_identifier": "mcap", "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total, "topics_with_message_count": topics,
        "compression_format": "", "compression_mode": "",
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": total}],
        "custom_data": custom, "ros_distro": "rosbags",
    }
