"""Check an MCAP bag for completeness and recover a truncated one (``kiro bag check`` / ``kiro bag recover``).

A bag whose writer died (SIGKILL, power loss, full disk) has no summary section: no chunk index,
no statistics, no footer. Every *complete* chunk before the cut is still intact and, being
self-contained (schemas, channels, messages, CRC), readable by a streaming reader;
:func:`check` counts them and :func:`recover` rewrites them into a valid, indexed bag.

Exit-status convention of :func:`check` (and ``kiro bag check``): ``OK`` 0, ``TRUNCATED`` 1
(recoverable; the report says how many messages), ``UNREADABLE`` 2 (missing, not MCAP, or
nothing recoverable before the first damaged record).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from .writer import DEFAULT_CHUNK_SIZE

MAGIC = b"\x89MCAP0\r\n"
OK, TRUNCATED, UNREADABLE = 0, 1, 2
STATUS_NAMES = {OK: "OK", TRUNCATED: "TRUNCATED", UNREADABLE: "UNREADABLE"}


class BagError(Exception):
    """A bag that cannot be used (missing, not MCAP, truncated where that is refused); one-line message."""


@dataclass
class ScanResult:
    """What a streaming pass over a bag found.

    Times are log times [ns]; ``messages`` counts only messages of complete, CRC-valid chunks.
    """

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    messages: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    start_ns: int | None = None
    end_ns: int | None = None
    complete: bool = False  # reached the footer and the closing magic
    error: str | None = None  # why the scan stopped early


@dataclass
class CheckReport:
    status: int
    path: str
    scan: ScanResult | None
    indexed: bool = False
    detail: str = ""

    def lines(self) -> list[str]:
        """Human-readable report (first line = verdict)."""
        s = self.scan
        if self.status == UNREADABLE:
            return [f"{self.path}: UNREADABLE: {self.detail}"]
        span = "" if s.start_ns is None else f", {(s.end_ns - s.start_ns) * 1e-9:.3f} s of log time"
        if self.status == OK:
            out = [f"{self.path}: OK: indexed, {s.messages} messages on {len(s.channels)} channels{span}"]
        else:
            out = [f"{self.path}: TRUNCATED: {s.messages} messages recoverable on {len(s.channels)} channels"
                   f"{span} ({self.detail}); run `kiro bag recover {self.path} OUT.mcap`"]
        out += [f"  {topic}: {n}" for topic, n in sorted(s.per_topic.items())]
        return out


def _is_mcap(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(len(MAGIC)) == MAGIC


def scan(path: str | PathLike, on_message=None) -> ScanResult:
    """Stream through ``path`` with CRC validation, up to the end or the first damaged record.

    ``on_message(message)`` is called for every recovered :class:`mcap.records.Message`, in file
    order. Never raises for damage; see :attr:`ScanResult.error`.
    """
    res = ScanResult()
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Message):
                    res.messages += 1
                    topic = res.channels[record.channel_id].topic if record.channel_id in res.channels else "?"
                    res.per_topic[topic] = res.per_topic.get(topic, 0) + 1
                    t = record.log_time
                    res.start_ns = t if res.start_ns is None else min(res.start_ns, t)
                    res.end_ns = t if res.end_ns is None else max(res.end_ns, t)
                    if on_message is not None:
                        on_message(record)
                elif isinstance(record, Schema):
                    res.schemas.setdefault(record.id, record)
                elif isinstance(record, Channel):
                    if record.id not in res.channels:
                        res.channels[record.id] = record
                        res.per_topic.setdefault(record.topic, 0)
                elif isinstance(record, Metadata):
                    res.metadata.append(record)
                elif isinstance(record, Header):
                    res.header = record
                elif isinstance(record, Footer):
                    res.complete = True
                elif isinstance(record, DataEnd):
                    pass
        except CRCValidationError as err:
            res.error = f"CRC mismatch: {err}"
        except (EndOfFile, EOFError, struct.error):
            res.error = "EndOfFile"
        except (McapError, ValueError, MemoryError) as err:
            res.error = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    return res


def _has_index(path: Path) -> bool:
    """True if the summary section (chunk indexes + statistics) can be read via the footer."""
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except (McapError, struct.error, ValueError, EOFError):
            return False
    return summary is not None and summary.statistics is not None and bool(summary.chunk_indexes or
                                                                           not summary.statistics.message_count)


def check(path: str | PathLike) -> CheckReport:
    """Classify ``path`` as OK (complete and indexed), TRUNCATED (recoverable) or UNREADABLE."""
    p = Path(path)
    if not p.is_file():
        return CheckReport(UNREADABLE, str(p), None, detail="no such file")
    if not _is_mcap(p):
        return CheckReport(UNREADABLE, str(p), None, detail="not an MCAP file (bad magic)")
    res = scan(p)
    if res.header is None:
        return CheckReport(UNREADABLE, str(p), res, detail=f"no MCAP header ({res.error})")
    if res.complete and res.error is None and _has_index(p):
        return CheckReport(OK, str(p), res, indexed=True)
    detail = res.error or "no summary section"
    if res.complete:
        detail = "summary section missing or damaged"
    elif detail == "EndOfFile":
        detail = "file ends inside a record: writer did not close it"
    return CheckReport(TRUNCATED, str(p), res, detail=detail)


def recover(src: str | PathLike, out: str | PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE) -> ScanResult:
    """Rewrite what :func:`scan` can read of ``src`` into a complete, indexed bag ``out``.

    Keeps the header's profile and library, every schema, channel (ids and metadata, e.g.
    ``offered_qos_profiles``), Metadata record and message (log/publish times, sequence, bytes)
    of the complete chunks. Zstd chunks with message indexes and statistics, like :class:`BagWriter`.

    Raises:
        BagError: ``src`` is missing, not MCAP, or ``out`` is the same file.
    """
    s, o = Path(src), Path(out)
    if not s.is_file():
        raise BagError(f"{s}: no such file")
    if not _is_mcap(s):
        raise BagError(f"{s}: not an MCAP file (bad magic)")
    if o.exists() and o.resolve() == s.resolve():
        raise BagError("recover: OUT must differ from BAG")
    messages: list[Message] = []
    res = scan(s, on_message=messages.append)
    if res.header is None:
        raise BagError(f"{s}: no MCAP header; nothing to recover ({res.error})")
    with open(o, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD, index_types=IndexType.ALL,
                   repeat_channels=True, repeat_schemas=True, use_chunking=True, use_statistics=True,
                   use_summary_offsets=True)
        w.start(profile=res.header.profile, library=res.header.library)
        schema_ids = {}
        for sid, schema in res.schemas.items():
            schema_ids[sid] = w.register_schema(schema.name, schema.encoding, schema.data)
        channel_ids = {}
        for cid, ch in res.channels.items():
            channel_ids[cid] = w.register_channel(ch.topic, ch.message_encoding, schema_ids.get(ch.schema_id, 0),
                                                  dict(ch.metadata))
        for md in res.metadata:
            w.add_metadata(md.name, dict(md.metadata))
        for m in messages:
            if m.channel_id in channel_ids:
                w.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    return res
