"""A lean MCAP writer: the byte layout of ``mcap.writer.Writer``, without its per-message Python.

``mcap``'s Writer builds every Message record field by field through a BytesIO (a dozen Python
calls per message, ~35 us each under a recording load; bench/bench_recorder.py). This writer
appends one packed 31-byte record header and the payload to a ``bytearray`` chunk, and keeps each
channel's message index as an ``array('Q')`` of (log time, offset) pairs, so a message costs one
``struct.pack`` and a few appends. Everything that happens once per chunk or per file (chunk,
message index, chunk index, schema, channel, metadata, statistics, summary offsets, footer) is
written with ``mcap.records``, in the same order and with the same options as
``Writer(chunk_size, compression, index_types=IndexType.ALL, repeat_channels=True,
repeat_schemas=True, use_chunking=True, use_statistics=True, use_summary_offsets=True,
enable_data_crcs=True)``: for the
same calls both produce the same bytes (test/test_chunk_writer.py), so readers see rosbag2's MCAP
layout unchanged.

The DataEnd record carries the CRC-32 of the whole data section (magic to DataEnd): it covers what
no chunk CRC does, the Header and the Metadata records (the run's scenario and config, its end
record), so ``bag.verify`` can refuse a bag whose metadata was damaged.

Sequence numbers are assigned here (0, 1, 2, ... per channel), as :class:`~.writer.BagWriter`
always did.
"""

from __future__ import annotations

import struct
import sys
import zlib
from array import array
from collections.abc import Callable

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.writer import MCAP0_MAGIC

_MESSAGE = struct.Struct("<BQHIQQ")
"""Message record header: opcode, record length, channel id, sequence, log time, publish time."""
_MESSAGE_FIXED = _MESSAGE.size - 9
_MESSAGE_INDEX = struct.Struct("<BQHI")
"""Message index record header: opcode, record length, channel id, byte length of the pairs."""
_FOOTER_CRC = struct.Struct("<BQQQ")

if sys.byteorder != "little":  # pragma: no cover - array('Q').tobytes() is the index on little-endian hosts
    raise ImportError("kiro_hydraulic.bag.chunk_writer writes message indexes as native arrays: little-endian only")


def _compressor(name: str) -> tuple[str, Callable[[bytes], bytes]]:
    if name == "zstd":
        return "zstd", zstandard.ZstdCompressor(level=3).compress  # = zstandard.compress(data), mcap's call
    if name == "lz4":
        import lz4.frame
        return "lz4", lz4.frame.compress
    if name == "none":
        return "", bytes
    raise ValueError(f"compression must be one of ['lz4', 'none', 'zstd'], not {name!r}")


class ChunkWriter:
    """Write an MCAP file to ``stream`` (needs ``write`` and ``tell``; every write is handed on at once).

    Args:
        stream: binary output; it is not closed by :meth:`finish`.
        chunk_size: uncompressed bytes after which a chunk is closed.
        compression: ``"zstd"``, ``"lz4"`` or ``"none"``.
    """

    def __init__(self, stream, chunk_size: int, compression: str = "zstd") -> None:
        self._stream = stream
        self._chunk_size = chunk_size
        self._compression, self._compress = _compressor(compression)
        self._records = RecordBuilder()
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._sequence: dict[int, int] = {}
        self._index: dict[int, array] = {}
        self._chunk_order: list[int] = []  # channels in order of their first message in this chunk
        self._first_order: list[int] = []  # channels in order of their first message in the file
        self._message_count = 0
        self._start_time = 0
        self._end_time = 0
        self._data_crc = 0  # CRC-32 of everything written so far, up to DataEnd

    def _write(self, data: bytes) -> None:
        self._data_crc = zlib.crc32(data, self._data_crc)
        self._stream.write(data)

    def _emit(self) -> None:
        self._write(self._records.end())

    def start(self, profile: str, library: str) -> None:
        """Magic and Header record."""
        self._write(MCAP0_MAGIC)
        Header(profile, library).write(self._records)
        self._emit()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Schema record (into the chunk in progress, as mcap does); returns its id (1, 2, ...)."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas.append(schema)
        self._append_record(schema)
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str]) -> int:
        """Channel record (into the chunk in progress); returns its id (1, 2, ...)."""
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=message_encoding,
                          schema_id=schema_id, metadata=metadata)
        self._channels.append(channel)
        self._sequence[channel.id] = 0
        self._index[channel.id] = array("Q")
        self._append_record(channel)
        return channel.id

    def _append_record(self, record) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._chunk += builder.end()
        if len(self._chunk) > self._chunk_size:
            self._finalize_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Metadata record, outside any chunk (indexed in the summary)."""
        self._emit()
        offset = self._stream.tell()
        Metadata(name=name, metadata=data).write(self._records)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=self._records.count, name=name))
        self._emit()

    def write(self, channel_id: int, log_time_ns: int, data: bytes, publish_time_ns: int | None = None) -> None:
        """Append one message to the chunk in progress (sequence = the channel's count so far)."""
        sequence = self._sequence[channel_id]
        self._sequence[channel_id] = sequence + 1
        index = self._index[channel_id]
        if not index:
            self._chunk_order.append(channel_id)
            if not sequence:
                self._first_order.append(channel_id)
        chunk = self._chunk
        index.append(log_time_ns)
        index.append(len(chunk))
        chunk += _MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence, log_time_ns,
                               log_time_ns if publish_time_ns is None else publish_time_ns)
        chunk += data
        self._chunk_messages += 1
        if len(chunk) > self._chunk_size:
            self._finalize_chunk()

    def _finalize_chunk(self) -> None:
        if not self._chunk_messages:
            return
        data = bytes(self._chunk)
        order = self._chunk_order
        start = min(min(self._index[c][0::2]) for c in order)
        end = max(max(self._index[c][0::2]) for c in order)
        if self._message_count:
            self._start_time, self._end_time = min(start, self._start_time), max(end, self._end_time)
        else:
            self._start_time, self._end_time = start, end
        self._message_count += self._chunk_messages
        compressed = self._compress(data)
        chunk = Chunk(compression=self._compression, data=compressed, message_start_time=start,
                      message_end_time=end, uncompressed_crc=zlib.crc32(data), uncompressed_size=len(data))
        self._emit()
        chunk_offset = self._stream.tell()
        chunk.write(self._records)
        chunk_length = self._records.count
        self._emit()
        index_offset = self._stream.tell()
        offsets: dict[int, int] = {}
        parts = []
        position = index_offset
        for channel_id in order:
            pairs = self._index[channel_id]
            header = _MESSAGE_INDEX.pack(Opcode.MESSAGE_INDEX, 6 + 8 * len(pairs), channel_id, 8 * len(pairs))
            offsets[channel_id] = position
            parts += (header, pairs.tobytes())
            position += len(header) + 8 * len(pairs)
            self._index[channel_id] = array("Q")
        self._write(b"".join(parts))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_offset,
            chunk_length=chunk_length, message_index_offsets=offsets, message_index_length=position - index_offset,
            compression=self._compression, compressed_size=len(compressed), uncompressed_size=len(data)))
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._chunk_order = []

    def flush(self) -> None:
        """Close the chunk in progress (if it holds messages) and hand it to the stream."""
        self._finalize_chunk()
        self._emit()

    def finish(self) -> None:
        """Last chunk, DataEnd, the summary (schemas, channels, statistics, chunk/attachment/metadata
        indexes, summary offsets), Footer and closing magic."""
        self._finalize_chunk()
        self._emit()
        DataEnd(self._data_crc).write(self._records)
        self._stream.write(self._records.end())
        summary_start = self._stream.tell()
        summary = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: Opcode, records) -> None:
            begin = summary.count
            for record in records:
                record.write(summary)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=summary.count - begin))

        statistics = Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0, metadata_count=len(self._metadata_indexes),
            chunk_count=len(self._chunk_indexes), message_start_time=self._start_time,
            message_end_time=self._end_time,
            channel_message_counts={c: self._sequence[c] for c in self._first_order})
        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + summary.count
        for offset in offsets:
            offset.write(summary)
        data = summary.end()
        crc = zlib.crc32(_FOOTER_CRC.pack(Opcode.FOOTER, 20, summary_start, summary_offset_start), zlib.crc32(data))
        self._stream.write(data)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
               summary_crc=crc).write(self._records)
        self._emit()
        self._stream.write(MCAP0_MAGIC)
