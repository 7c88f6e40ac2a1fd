"""An MCAP storage for rosbags' Writer whose data reaches the disk while recording, not at close.

rosbags' own MCAP storage keeps a chunk in memory until it holds 1 MiB and writes the index only
at close, so a killed recorder leaves a file no reader opens, and a slow topic's last messages sit
in memory for as long as the chunk takes to fill. This one closes a chunk when it holds
`chunk_bytes` or when its first message is `flush_interval_s` old (`flush_if_due`, called by the
recorder's writer thread also while no message arrives), writes the chunk and its message indexes
in one system call, unbuffered, from a worker thread, and fsyncs what it wrote at most every
`flush_interval_s` (an fsync after every 8 MiB chunk of a 1280x720 RGB-D stream kept the writer
waiting on the disk two thirds of the time: 80 MB/s and 633 frames dropped in 30 s of
`bench record --config rgbd_mm`, against 138 MB/s and none with one fsync per interval). After a SIGKILL
everything older than the flush interval is in the file; after a power cut, everything fsynced:
all but about the last two flush intervals. `pa-bicoop bag recover`
(data/bag_recovery.py) then rebuilds the summary and metadata from what is there.

The channel metadata carries the offered QoS profiles and the type hash (as rosbag2's own MCAP
plugin does), so recovery can rebuild metadata.yaml from the file alone.
"""

from __future__ import annotations

import os
import time
from collections import defaultdict, deque
from concurrent.futures import Future, ThreadPoolExecutor
from importlib.metadata import version
from pathlib import Path
from typing import cast

from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinitionFormat
from rosbags.rosbag2 import StoragePlugin, Writer

from pa_bicoop_ros.data import mcap_file
from pa_bicoop_ros.data.mcap_file import Channel, ChunkIndex, Schema

FLUSH_INTERVAL_S = 0.25  # a message is in the file at most this (plus one writer-loop tick) after it is written
CHUNK_BYTES = 8 << 20
_IN_FLIGHT = 4  # chunks handed over and not yet written
_COMPRESSION_THREADS = 2  # a chunk's compression is one thread's work; two keep up with twice the rate
COMPRESSIONS = tuple(mcap_file.COMPRESSORS)  # "" (none), lz4, zstd: per chunk, in the writer thread
QOS_KEY = "offered_qos_profiles"
TYPE_HASH_KEY = "topic_type_hash"


class DurableMcapStorage:
    """rosbags' StorageWriter protocol (path, add_msgtype, add_connection, write, close, abort) + flush_if_due.

    The calling thread only copies messages into the open chunk; `_COMPRESSION_THREADS` threads
    checksum and compress closed chunks side by side, and one worker writes and fsyncs them in
    order (all of which release the GIL), so the disk and the compressors work while the next
    chunk fills. At most `_IN_FLIGHT` chunks wait: a disk or a compressor that cannot keep up
    slows the caller (whose queue then counts the drops) instead of growing memory.
    """

    def __init__(self, path: Path, compression_mode=None, *, compression: str = "",
                 flush_interval_s: float = FLUSH_INTERVAL_S, chunk_bytes: int = CHUNK_BYTES) -> None:
        if compression not in mcap_file.COMPRESSORS:
            raise ValueError(f"compression must be one of {', '.join(map(repr, COMPRESSIONS))}, got {compression!r}")
        self.path = path / f"{path.name}.mcap"
        self.compression = compression
        self.flush_interval_s = flush_interval_s
        self.chunk_bytes = chunk_bytes
        self._file = self.path.open("xb", buffering=0)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-writer")
        self._compressors = ThreadPoolExecutor(max_workers=_COMPRESSION_THREADS, thread_name_prefix="mcap-compress")
        self._in_flight: deque[Future] = deque()
        self._offset = 0  # the worker's: where the next record goes
        self.schemas: list[Schema] = []
        self.channels: list[Channel] = []
        self.chunks: list[ChunkIndex] = []  # the worker's, complete after close
        self.bytes_in = 0  # uncompressed record bytes, for the compression ratio
        self._unsynced = False
        self._last_sync = time.monotonic()
        self._new_chunk()
        self._submit(self._append, [mcap_file.MAGIC + mcap_file.header_record(
            f"pa_bicoop_ros+rosbags-{version('rosbags')}")])

    def add_msgtype(self, connection: Connection) -> None:
        encoding = "ros2msg" if connection.msgdef.format == MessageDefinitionFormat.MSG else "ros2idl"
        schema = Schema(len(self.schemas) + 1, connection.msgtype, encoding, connection.msgdef.data.encode())
        self.schemas.append(schema)
        self._submit(self._append, [mcap_file.schema_record(schema)])

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        schema_id = next(schema.id for schema in self.schemas if schema.name == connection.msgtype)
        ext = cast(ConnectionExtRosbag2, connection.ext)
        channel = Channel(connection.id, schema_id, connection.topic, ext.serialization_format,
                          {QOS_KEY: offered_qos_profiles, TYPE_HASH_KEY: connection.digest})
        self.channels.append(channel)
        self._submit(self._append, [mcap_file.channel_record(channel)])
        self._submit(self._sync)  # a topic's channel is durable before its first message

    def write(self, connection: Connection, timestamp: int, data: bytes | memoryview) -> None:
        if not self._chunk:
            self._chunk_opened = time.monotonic()
        self._entries[connection.id].append((timestamp, len(self._chunk)))
        self._chunk += mcap_file.message_record_head(connection.id, timestamp, len(data))
        self._chunk += data
        self._start_time = min(self._start_time, timestamp)
        self._end_time = max(self._end_time, timestamp)
        if len(self._chunk) >= self.chunk_bytes:
            self._close_chunk()

    def flush_if_due(self) -> None:
        """Close the open chunk if its first message is flush_interval_s old; fsync what was written
        if the last fsync is flush_interval_s old."""
        if self._chunk and time.monotonic() - self._chunk_opened >= self.flush_interval_s:
            self._close_chunk()
        if self._unsynced and time.monotonic() - self._last_sync >= self.flush_interval_s:
            self._submit(self._sync)
            self._last_sync = time.monotonic()
        self._collect(wait=False)  # a failed write surfaces here, not only at close

    def close(self, version: int, metadata: str) -> None:
        """Write the last chunk, rosbag2's metadata record, the summary and the footer."""
        del version  # rosbags' protocol; the metadata text says it
        if self._chunk:
            self._close_chunk()
        self._submit(self._finish, metadata)
        self._shutdown()
        self._file.close()

    def abort(self) -> None:
        """Close without a summary: what was written stays recoverable."""
        try:
            self._shutdown()
        finally:
            self._file.close()

    def _new_chunk(self) -> None:
        self._chunk = bytearray()
        self._entries: dict[int, list[tuple[int, int]]] = defaultdict(list)
        self._start_time, self._end_time = 2**63 - 1, 0
        self._chunk_opened = 0.0

    def _close_chunk(self) -> None:
        self.bytes_in += len(self._chunk)
        compressed = self._compressors.submit(mcap_file.chunk_record, self._chunk, self._start_time, self._end_time,
                                              self.compression)
        self._submit(self._write_chunk, compressed, len(self._chunk), self._start_time, self._end_time, self._entries)
        self._new_chunk()

    def _submit(self, job, *args) -> None:
        self._collect(wait=len(self._in_flight) >= _IN_FLIGHT)
        self._in_flight.append(self._worker.submit(job, *args))
        self._unsynced = job is not self._sync

    def _collect(self, wait: bool) -> None:
        """Drop finished jobs, raising a failed one's error; with `wait`, first wait for the oldest."""
        if wait and self._in_flight:
            self._in_flight.popleft().result()
        while self._in_flight and self._in_flight[0].done():
            self._in_flight.popleft().result()

    def _shutdown(self) -> None:
        self._worker.shutdown(wait=True)
        self._compressors.shutdown(wait=True)
        self._collect(wait=False)

    # --- the worker's jobs, in submission order ---------------------------------------------------

    def _write_chunk(self, compressed: Future, uncompressed_size: int, start_time: int, end_time: int,
                     entries: dict) -> None:
        buffers, index = mcap_file.chunk_with_indexes(compressed.result(), uncompressed_size, start_time, end_time,
                                                      self.compression, entries, self._offset)
        self._append(buffers)
        self.chunks.append(index)

    def _finish(self, metadata: str) -> None:
        metadata_offset = self._offset
        self._append([mcap_file.metadata_record("rosbag2", {"serialized_metadata": metadata})])
        metadata_index = (metadata_offset, self._offset - metadata_offset, "rosbag2")
        self._append([mcap_file.summary_and_footer(self._offset, self.schemas, self.channels, self.chunks,
                                                   [metadata_index])])
        self._sync()

    def _append(self, buffers: list) -> None:
        """Write the buffers in order, in as few system calls as the kernel allows."""
        views = [memoryview(buffer).cast("B") for buffer in buffers]
        self._offset += sum(len(view) for view in views)
        while views:
            written = os.writev(self._file.fileno(), views)
            while views and written >= len(views[0]):
                written -= len(views[0])
                views.pop(0)
            if views:
                views[0] = views[0][written:]

    def _sync(self) -> None:
        os.fsync(self._file.fileno())


class DurableWriter(Writer):
    """rosbags' Writer with MCAP written by DurableMcapStorage (sqlite3 as rosbags writes it)."""

    def __init__(self, path: Path | str, *, compression: str = "", **storage_options) -> None:
        super().__init__(path, version=9, storage_plugin=StoragePlugin.MCAP)
        self.STORAGE_PLUGINS = {StoragePlugin.MCAP: lambda bag, mode: DurableMcapStorage(
            bag, mode, compression=compression, **storage_options)}

    def flush_if_due(self) -> None:
        if self.storage is not None:
            cast(DurableMcapStorage, self.storage).flush_if_due()
