"""Verify a bag before its numbers are believed (``kiro summary``, ``kiro report``, ``kiro sweep``).

A complete MCAP bag is trusted only if

* its summary section matches the footer's CRC,
* its data section (magic to DataEnd: the Header and Metadata records, which no chunk CRC covers)
  matches the DataEnd record's CRC, when the writer computed one (kiro's writers do; 0 = not
  computed, as in bags of other writers and kiro's before that),
* every chunk the summary indexes is a chunk record whose decompressed bytes match the chunk's
  CRC (a chunk with CRC 0, "not computed", is only parsed),
* every record in every chunk parses, and the messages counted per channel equal the summary's
  statistics (total and per channel).

A truncated bag (no summary) or a damaged one raises :class:`BagDamaged` with one line that names
what is wrong (the chunk: its number, byte offset and log-time span) and ``kiro bag recover`` as the
way out. Reading a whole 12 s kiro bag this way costs ~0.2 s (zstd and CRC-32 are C code; the record
walk is one ``unpack_from`` per record).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

from .check import MAGIC, OK, BagError, check

_OP_CHUNK, _OP_MESSAGE, _OP_FOOTER, _OP_DATA_END = 0x06, 0x05, 0x02, 0x0F
_DATA_END = struct.Struct("<BQI")  # opcode, length (4), data section CRC
_REC = struct.Struct("<BQ")  # opcode, record length
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression-name length
_FOOTER = struct.Struct("<BQQQI")  # opcode, length (20), summary start, summary-offset start, crc
_FOOTER_LEN = _FOOTER.size + len(MAGIC)


class BagDamaged(BagError):
    """A bag that is truncated, or whose chunks, summary or counts do not check out (one-line message)."""


@dataclass
class Verified:
    """What :func:`verify` checked: chunks (with CRC checked), messages per topic."""

    chunks: int
    crc_checked: int
    messages: int
    per_topic: dict[str, int]


def _way_out(path: Path) -> str:
    return f"run `kiro bag recover {path} OUT.mcap` to keep what is intact"


def verify(path: str | PathLike) -> Verified:
    """Check ``path`` as described in the module docstring; :class:`BagError` / :class:`BagDamaged` if not."""
    p = Path(path)
    if not p.is_file():
        raise BagError(f"{p}: no such file" if not p.exists() else f"{p}: not a file")
    data = p.read_bytes()
    if not data.startswith(MAGIC):
        raise BagError(f"{p}: not an MCAP file (bad magic)")
    if len(data) < len(MAGIC) + _FOOTER_LEN or not data.endswith(MAGIC):
        report = check(p)
        raise BagDamaged(report.lines()[0] if report.status != OK else f"{p}: no closing magic; {_way_out(p)}")
    op, length, summary_start, _offset_start, crc = _FOOTER.unpack_from(data, len(data) - _FOOTER_LEN)
    footer_at = len(data) - _FOOTER_LEN
    if op != _OP_FOOTER or length != 20 or not len(MAGIC) <= summary_start <= footer_at:
        raise BagDamaged(f"{p}: damaged: the footer is not valid; {_way_out(p)}")
    if crc and zlib.crc32(data[footer_at:footer_at + 1 + 8 + 16], zlib.crc32(data[summary_start:footer_at])) != crc:
        raise BagDamaged(f"{p}: damaged: the summary section fails its CRC; {_way_out(p)}")
    summary = _summary(p)
    topics = {cid: ch.topic for cid, ch in summary.channels.items()}
    counts: dict[int, int] = {}
    indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    crc_checked = 0
    for i, idx in enumerate(indexes):
        where = (f"chunk {i + 1} of {len(indexes)} at byte {idx.chunk_start_offset} (log time "
                 f"{idx.message_start_time * 1e-9:.3f}-{idx.message_end_time * 1e-9:.3f} s)")
        try:
            crc_checked += _check_chunk(data, idx, counts)
        except _ChunkError as err:
            raise BagDamaged(f"{p}: damaged: {where} {err}; {_way_out(p)}") from None
    stats = summary.statistics
    total = sum(counts.values())
    if stats is None:
        raise BagDamaged(f"{p}: damaged: no statistics in the summary; {_way_out(p)}")
    if total != stats.message_count:
        raise BagDamaged(f"{p}: damaged: {total} messages in the chunks, the statistics say {stats.message_count}; "
                         f"{_way_out(p)}")
    for cid, n in stats.channel_message_counts.items():
        if counts.get(cid, 0) != n:
            raise BagDamaged(f"{p}: damaged: topic {topics.get(cid, cid)}: {counts.get(cid, 0)} messages in the "
                             f"chunks, the statistics say {n}; {_way_out(p)}")
    _check_data_section(p, data, summary_start)  # after the chunks: a damaged chunk is named by them
    return Verified(len(indexes), crc_checked, total, {topics.get(c, str(c)): n for c, n in counts.items()})


def _check_data_section(p: Path, data: bytes, summary_start: int) -> None:
    """The DataEnd record right before the summary, and its CRC of the data section when it has one."""
    at = summary_start - _DATA_END.size
    if at < len(MAGIC):
        raise BagDamaged(f"{p}: damaged: no DataEnd record before the summary; {_way_out(p)}")
    op, length, crc = _DATA_END.unpack_from(data, at)
    if op != _OP_DATA_END or length != 4:
        raise BagDamaged(f"{p}: damaged: no DataEnd record before the summary; {_way_out(p)}")
    if crc and zlib.crc32(data[:at]) != crc:
        raise BagDamaged(f"{p}: damaged: the data section (header, metadata and chunks) fails its CRC; "
                         f"{_way_out(p)}")


def _summary(p: Path):
    from mcap.reader import make_reader

    try:
        with open(p, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as err:  # the mcap reader raises several types for a damaged summary
        raise BagDamaged(f"{p}: damaged: the summary section is unreadable ({type(err).__name__}); "
                         f"{_way_out(p)}") from None
    if summary is None:
        raise BagDamaged(f"{p}: damaged: no summary section; {_way_out(p)}")
    return summary


class _ChunkError(Exception):
    pass


def _check_chunk(data: bytes, idx, counts: dict[int, int]) -> int:
    """Parse the chunk ``idx`` points at, check its CRC (return 1 if checked) and count its messages."""
    at = idx.chunk_start_offset
    if at + _REC.size + _CHUNK_HEAD.size > len(data):
        raise _ChunkError("lies beyond the end of the file")
    op, length = _REC.unpack_from(data, at)
    if op != _OP_CHUNK or length + _REC.size != idx.chunk_length:
        raise _ChunkError("is not a chunk record where the index says")
    _start, _end, size, crc, name_len = _CHUNK_HEAD.unpack_from(data, at + _REC.size)
    pos = at + _REC.size + _CHUNK_HEAD.size
    compression = data[pos:pos + name_len].decode("utf-8", "replace")
    pos += name_len
    (n,) = struct.unpack_from("<Q", data, pos)
    pos += 8
    end = at + _REC.size + length
    if pos + n > end:
        raise _ChunkError("has a records length beyond the record")
    body = data[pos:pos + n]
    try:
        if compression == "zstd":
            import zstandard

            raw = zstandard.ZstdDecompressor().decompress(body, max_output_size=size)
        elif compression == "lz4":
            import lz4.frame

            raw = lz4.frame.decompress(body)
        elif compression == "":
            raw = body
        else:
            raise _ChunkError(f"uses an unknown compression '{compression}'")
    except _ChunkError:
        raise
    except Exception as err:
        raise _ChunkError(f"does not decompress ({type(err).__name__})") from None
    if len(raw) != size:
        raise _ChunkError(f"decompresses to {len(raw)} bytes, not {size}")
    if crc and zlib.crc32(raw) != crc:
        raise _ChunkError("fails its CRC")
    k = 0
    while k < len(raw):
        if k + _REC.size > len(raw):
            raise _ChunkError("ends inside a record")
        op, length = _REC.unpack_from(raw, k)
        if k + _REC.size + length > len(raw):
            raise _ChunkError("ends inside a record")
        if op == _OP_MESSAGE:
            if length < 2 + 4 + 8 + 8:
                raise _ChunkError("holds a message record too short to be one")
            (cid,) = struct.unpack_from("<H", raw, k + _REC.size)
            counts[cid] = counts.get(cid, 0) + 1
        k += _REC.size + length
    return 1 if crc else 0
