"""The MCAP file format (mcap.dev/spec), the parts a rosbag2 bag uses: records to bytes and back.

Shared by the durable bag writer (data/mcap_storage.py) and bag recovery (data/bag_recovery.py):
both write the same data section (schemas, channels, chunks each followed by its message indexes)
and the same summary (schemas, channels, chunk indexes, statistics, summary offsets) and footer.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import BinaryIO, Iterator

import lz4.frame
from backports import zstd

MAGIC = b"\x89MCAP0\r\n"
PROFILE = "ros2"


class Op:
    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


COMPRESSORS = {"": lambda data: data, "lz4": lz4.frame.compress, "zstd": lambda data: zstd.compress(data, 1)}
DECOMPRESSORS = {"": lambda data: data, "lz4": lz4.frame.decompress, "zstd": zstd.decompress}
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # record head + channel, sequence, log time, publish time
_FOOTER_LENGTH = 1 + 8 + 8 + 8 + 4 + len(MAGIC)


class McapFormatError(ValueError):
    """Bytes that are not the MCAP record they should be."""


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class ChunkIndex:
    start_time: int
    end_time: int
    offset: int  # of the chunk record in the file
    length: int  # of the chunk record
    message_index_offsets: dict[int, int]  # channel -> file offset of its message index record
    message_index_length: int
    compression: str
    compressed_size: int
    uncompressed_size: int
    channel_counts: dict[int, int] = field(default_factory=dict)  # for the statistics; not in the record


# --- encoding ------------------------------------------------------------------------------------

def _string(text: str) -> bytes:
    data = text.encode()
    return struct.pack("<I", len(data)) + data


def _string_map(entries: dict[str, str]) -> bytes:
    body = b"".join(_string(key) + _string(value) for key, value in entries.items())
    return struct.pack("<I", len(body)) + body


def record(op: int, body: bytes) -> bytes:
    return _RECORD_HEAD.pack(op, len(body)) + body


def header_record(library: str) -> bytes:
    return record(Op.HEADER, _string(PROFILE) + _string(library))


def schema_record(schema: Schema) -> bytes:
    body = struct.pack("<H", schema.id) + _string(schema.name) + _string(schema.encoding)
    return record(Op.SCHEMA, body + struct.pack("<I", len(schema.data)) + schema.data)


def channel_record(channel: Channel) -> bytes:
    body = struct.pack("<HH", channel.id,
                       channel.schema_id) + _string(channel.topic) + _string(channel.message_encoding)
    return record(Op.CHANNEL, body + _string_map(channel.metadata))


def message_record_head(channel_id: int, log_time: int, data_length: int) -> bytes:
    """The bytes before a message's data (its record head and fields): the data follows unchanged."""
    return _MESSAGE_HEAD.pack(Op.MESSAGE, 2 + 4 + 8 + 8 + data_length, channel_id, 0, log_time, log_time)


def chunk_record(records: bytes | bytearray, start_time: int, end_time: int, compression: str) -> tuple[bytes, bytes]:
    """A chunk record holding `records`, as (its head, its payload): written one after the other,
    the payload need not be copied into one buffer with the head."""
    compressed = COMPRESSORS[compression](records)
    body = (struct.pack("<QQQI", start_time, end_time, len(records), zlib.crc32(records)) + _string(compression)
            + struct.pack("<Q", len(compressed)))
    return _RECORD_HEAD.pack(Op.CHUNK, len(body) + len(compressed)) + body, compressed


def message_index_record(channel_id: int, entries: list[tuple[int, int]]) -> bytes:
    """(log time, offset of the message in the chunk's uncompressed records) per message of a channel."""
    pairs = b"".join(struct.pack("<QQ", time, offset) for time, offset in entries)
    return record(Op.MESSAGE_INDEX, struct.pack("<HI", channel_id, len(pairs)) + pairs)


def metadata_record(name: str, entries: dict[str, str]) -> bytes:
    return record(Op.METADATA, _string(name) + _string_map(entries))


def chunk_with_indexes(chunk: tuple[bytes, bytes], uncompressed_size: int, start_time: int, end_time: int,
                       compression: str, entries: dict[int, list[tuple[int, int]]],
                       offset: int) -> tuple[list, ChunkIndex]:
    """A chunk record (chunk_record's head and payload) followed by its message indexes, as buffers to
    write in order at `offset`, and its index."""
    head, payload = chunk
    chunk_length = len(head) + len(payload)
    position = offset + chunk_length
    parts, index_offsets = [head, payload], {}
    for channel_id, channel_entries in entries.items():
        index_offsets[channel_id] = position
        parts.append(message_index_record(channel_id, channel_entries))
        position += len(parts[-1])
    index = ChunkIndex(start_time, end_time, offset, chunk_length, index_offsets, position - offset - chunk_length,
                       compression, len(payload), uncompressed_size,
                       {channel_id: len(channel_entries) for channel_id, channel_entries in entries.items()})
    return parts, index


def summary_and_footer(offset: int, schemas: list[Schema], channels: list[Channel], chunks: list[ChunkIndex],
                       metadata_indexes: list[tuple[int, int, str]]) -> bytes:
    """Everything after the data section, written at `offset`: data end, summary, summary offsets, footer.

    `metadata_indexes` are (offset, length, name) of the metadata records in the data section."""
    out = bytearray(record(Op.DATA_END, struct.pack("<I", 0)))
    summary_start = offset + len(out)
    groups = []

    def group(op: int, records: list[bytes]) -> None:
        if records:
            groups.append((op, offset + len(out), sum(map(len, records))))
            out.extend(b"".join(records))

    group(Op.SCHEMA, [schema_record(schema) for schema in schemas])
    group(Op.CHANNEL, [channel_record(channel) for channel in channels])
    group(Op.CHUNK_INDEX, [_chunk_index_record(chunk) for chunk in chunks])
    group(Op.METADATA_INDEX, [record(Op.METADATA_INDEX, struct.pack("<QQ", position, length) + _string(name))
                              for position, length, name in metadata_indexes])
    counts: dict[int, int] = {channel.id: 0 for channel in channels}
    for chunk in chunks:
        for channel_id, count in chunk.channel_counts.items():
            counts[channel_id] = counts.get(channel_id, 0) + count
    start = min((chunk.start_time for chunk in chunks), default=0)
    end = max((chunk.end_time for chunk in chunks), default=0)
    channel_counts = b"".join(struct.pack("<HQ", key, value) for key, value in sorted(counts.items()))
    group(Op.STATISTICS, [record(Op.STATISTICS, struct.pack(
        "<QHIIIIQQI", sum(counts.values()), len(schemas), len(channels), 0, len(metadata_indexes), len(chunks),
        start, end, len(channel_counts)) + channel_counts)])
    summary_offset_start = offset + len(out)
    for op, position, length in groups:
        out.extend(record(Op.SUMMARY_OFFSET, struct.pack("<BQQ", op, position, length)))
    out.extend(record(Op.FOOTER, struct.pack("<QQI", summary_start, summary_offset_start, 0)))
    out.extend(MAGIC)
    return bytes(out)


def _chunk_index_record(chunk: ChunkIndex) -> bytes:
    offsets = b"".join(struct.pack("<HQ", key, value) for key, value in chunk.message_index_offsets.items())
    body = (struct.pack("<QQQQI", chunk.start_time, chunk.end_time, chunk.offset, chunk.length, len(offsets))
            + offsets + struct.pack("<Q", chunk.message_index_length) + _string(chunk.compression)
            + struct.pack("<QQ", chunk.compressed_size, chunk.uncompressed_size))
    return record(Op.CHUNK_INDEX, body)


# --- decoding ------------------------------------------------------------------------------------

class _Fields:
    """Reads the fields of one record's body in order; running past its end is a McapFormatError."""

    def __init__(self, body: bytes | memoryview) -> None:
        self.body = memoryview(body)
        self.position = 0

    def take(self, size: int) -> memoryview:
        if self.position + size > len(self.body):
            raise McapFormatError("a field runs past the end of its record")
        part = self.body[self.position:self.position + size]
        self.position += size
        return part

    def unpack(self, fmt: str) -> tuple:
        return struct.unpack(fmt, self.take(struct.calcsize(fmt)))

    def bytes(self) -> bytes:
        return bytes(self.take(self.unpack("<I")[0]))

    def string(self) -> str:
        try:
            return self.bytes().decode()
        except UnicodeDecodeError as error:
            raise McapFormatError(f"a string field is not UTF-8: {error}") from None

    def string_map(self) -> dict[str, str]:
        entries = _Fields(self.take(self.unpack("<I")[0]))
        result = {}
        while entries.position < len(entries.body):
            key = entries.string()
            result[key] = entries.string()
        return result

    def rest(self) -> memoryview:
        return self.take(len(self.body) - self.position)


def parse_schema(body: bytes) -> Schema:
    fields = _Fields(body)
    (schema_id,) = fields.unpack("<H")
    return Schema(schema_id, fields.string(), fields.string(), fields.bytes())


def parse_channel(body: bytes) -> Channel:
    fields = _Fields(body)
    channel_id, schema_id = fields.unpack("<HH")
    return Channel(channel_id, schema_id, fields.string(), fields.string(), fields.string_map())


@dataclass(frozen=True)
class ChunkContents:
    start_time: int
    end_time: int
    compression: str
    compressed_size: int
    records: bytes  # uncompressed


def parse_chunk(body: bytes) -> ChunkContents:
    """A chunk's records, decompressed and checked against its size and checksum."""
    fields = _Fields(body)
    start, end, size, crc = fields.unpack("<QQQI")
    compression = fields.string()
    if compression not in DECOMPRESSORS:
        raise McapFormatError(f"unknown chunk compression {compression!r}")
    payload = fields.take(fields.unpack("<Q")[0])
    try:
        records = DECOMPRESSORS[compression](bytes(payload))
    except Exception as error:  # each codec raises its own type for corrupt data
        raise McapFormatError(f"chunk does not decompress: {error}") from None
    if len(records) != size or (crc and zlib.crc32(records) != crc):
        raise McapFormatError("chunk size or checksum does not match its contents")
    return ChunkContents(start, end, compression, len(payload), records)


def parse_message_index(body: bytes) -> tuple[int, list[tuple[int, int]]]:
    fields = _Fields(body)
    (channel_id,) = fields.unpack("<H")
    pairs = fields.take(fields.unpack("<I")[0])
    return channel_id, [pair for pair in struct.iter_unpack("<QQ", pairs)]


def parse_message(body: bytes | memoryview) -> tuple[int, int]:
    """(channel id, log time) of a message record."""
    channel_id, _, log_time, _ = _Fields(body).unpack("<HIQQ")
    return channel_id, log_time


def iter_records(data: bytes | memoryview, offset: int = 0) -> Iterator[tuple[int, int, memoryview]]:
    """(op, offset, body) of each complete record in `data` from `offset`; a truncated one is an error."""
    view = memoryview(data)
    while offset < len(view):
        if offset + _RECORD_HEAD.size > len(view):
            raise McapFormatError(f"record at {offset} is truncated")
        op, length = _RECORD_HEAD.unpack_from(view, offset)
        body_start = offset + _RECORD_HEAD.size
        if body_start + length > len(view):
            raise McapFormatError(f"record at {offset} is truncated")
        yield op, offset, view[body_start:body_start + length]
        offset = body_start + length


def read_record(file: BinaryIO, offset: int, size: int) -> tuple[int, bytes] | None:
    """(op, body) of the record at `offset` of a file of `size` bytes; None if it is cut off."""
    if offset + _RECORD_HEAD.size > size:
        return None
    file.seek(offset)
    op, length = _RECORD_HEAD.unpack(file.read(_RECORD_HEAD.size))
    if offset + _RECORD_HEAD.size + length > size:
        return None
    return op, file.read(length)


def record_length(body: bytes) -> int:
    return _RECORD_HEAD.size + len(body)


def has_footer(file: BinaryIO, size: int) -> bool:
    """Whether the file ends with a complete MCAP footer (it was closed)."""
    if size < len(MAGIC) * 2 + _FOOTER_LENGTH:
        return False
    file.seek(size - _FOOTER_LENGTH)
    tail = file.read(_FOOTER_LENGTH)
    return tail[0] == Op.FOOTER and tail.endswith(MAGIC)
