"""MCAP bag writer producing files laid out like rosbag2's MCAP storage plugin (Jazzy).

Profile ``ros2``; one ``ros2msg`` schema per message type (see :mod:`.msgdefs`); one ``cdr``
channel per topic, with the ``offered_qos_profiles`` channel metadata rosbag2 uses for playback;
chunk and message indexes, statistics and summary offsets at :meth:`BagWriter.close`.

Crash behaviour: every completed chunk goes straight to the operating system (no user-space
buffer), so if the process dies without :meth:`BagWriter.close` the file is still readable, up to
its last completed chunk, by a non-seeking (streaming) MCAP reader; only the summary and the
chunk in progress are lost. With the default chunk size that is well under a second of data at
10 000 messages/s. Nothing is fsynced, so a power loss can lose more.
"""

from os import PathLike
from types import TracebackType

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

from . import msgdefs
from .chunk_writer import ChunkWriter

DEFAULT_CHUNK_SIZE = 256 * 1024
"""Uncompressed bytes per chunk: ~0.2 s of data at 10 000 messages/s of ~100 bytes."""

LIBRARY = f"kiro_hydraulic.bag ({LIBRARY_IDENTIFIER})"

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


def qos_yaml(reliability: str = "reliable", durability: str = "volatile", history: str = "keep_last",
             depth: int = 10) -> str:
    """One offered QoS profile as the YAML text rosbag2 (Jazzy, metadata version 9) stores.

    Policies are rmw's names (``reliable`` / ``best_effort``, ``volatile`` / ``transient_local``,
    ``keep_last`` / ``keep_all``). Deadline, lifespan and liveliness lease duration are
    ``{sec: 0, nsec: 0}`` (unspecified, the rclcpp default) and liveliness is ``automatic``.
    The text is a one-element YAML list without a trailing newline, as yaml-cpp dumps it.
    """
    zero = "\n    sec: 0\n    nsec: 0"
    return (
        f"- history: {history}\n"
        f"  depth: {depth}\n"
        f"  reliability: {reliability}\n"
        f"  durability: {durability}\n"
        f"  deadline:{zero}\n"
        f"  lifespan:{zero}\n"
        "  liveliness: automatic\n"
        f"  liveliness_lease_duration:{zero}\n"
        "  avoid_ros_namespace_conventions: false"
    )


def qos_policies(text: str) -> tuple[str, str, str, int]:
    """``"reliable, volatile, keep_last 10"`` (the topic table's form) -> (reliability, durability, history, depth)."""
    parts = [p.strip() for p in text.split(",")]
    history = parts[2].split()
    return parts[0], parts[1], history[0], int(history[1]) if len(history) > 1 else 10


def qos_yaml_from_text(text: str) -> str:
    """Offered-QoS YAML (:func:`qos_yaml`) for a topic-table QoS text."""
    return qos_yaml(*qos_policies(text))


class _WriteThroughFile:
    """Binary file whose every write reaches the OS at once (what mcap's Writer needs of a stream)."""

    def __init__(self, path: str | PathLike) -> None:
        self._raw = open(path, "wb", buffering=0)

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            view = view[self._raw.write(view):]
        return len(data)

    def tell(self) -> int:
        return self._raw.tell()

    def flush(self) -> None:
        """Nothing is buffered."""

    def close(self) -> None:
        self._raw.close()


class BagWriter:
    """Write one MCAP bag; usable as a context manager (closing it on exit, also on error).

    Args:
        path: output file (conventionally ``*.mcap``); overwritten.
        chunk_size: uncompressed bytes after which a chunk is compressed and written.
        compression: chunk compression, ``"zstd"``, ``"lz4"`` or ``"none"``.
        backend: ``"chunk"`` (default): :class:`~.chunk_writer.ChunkWriter`, a few Python operations per
            message; ``"mcap"``: the ``mcap`` package's Writer (same bytes, ~10x the per-message cost;
            kept to compare against).
    """

    def __init__(self, path: str | PathLike, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd", backend: str = "chunk") -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, not {compression!r}")
        if backend not in ("chunk", "mcap"):
            raise ValueError(f"backend must be 'chunk' or 'mcap', not {backend!r}")
        self._file = _WriteThroughFile(path)
        if backend == "chunk":
            self._mcap = ChunkWriter(self._file, chunk_size, compression)
            self.write = self._mcap.write  # the hot path: no extra call layer, same signature and sequences
        else:
            self._mcap = Writer(self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression],
                                index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
                                use_chunking=True, use_statistics=True, use_summary_offsets=True,
                                enable_data_crcs=True)
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._closed = False

    def add_topic(self, topic: str, schema_name: str, qos_profiles_yaml: str | None = None) -> int:
        """Register ``topic`` carrying ``schema_name`` (``pkg/msg/Type``); return its channel id.

        ``qos_profiles_yaml`` is the channel's ``offered_qos_profiles`` (default :func:`qos_yaml`).
        """
        if topic in self._channel_ids:
            raise ValueError(f"topic {topic!r} already added")
        schema_id = self._schema_ids.get(schema_name)
        if schema_id is None:
            data = msgdefs.definition(schema_name).encode()
            schema_id = self._mcap.register_schema(name=schema_name, encoding="ros2msg", data=data)
            self._schema_ids[schema_name] = schema_id
        qos = qos_yaml() if qos_profiles_yaml is None else qos_profiles_yaml
        channel_id = self._mcap.register_channel(topic=topic, message_encoding="cdr", schema_id=schema_id,
                                                 metadata={"offered_qos_profiles": qos})
        self._channel_ids[topic] = channel_id
        self._sequence[channel_id] = 0
        return channel_id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write an MCAP Metadata record (string key/values), e.g. the run's scenario and config."""
        self._mcap.add_metadata(name, {str(k): str(v) for k, v in data.items()})

    def write(self, channel_id: int, log_time_ns: int, data: bytes,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR message (see :mod:`.cdr`) to a channel returned by :meth:`add_topic`.

        Times are integer nanoseconds; ``publish_time_ns`` defaults to ``log_time_ns``. Messages get
        the per-channel sequence numbers 0, 1, 2, ...
        """
        sequence = self._sequence[channel_id]
        self._sequence[channel_id] = sequence + 1
        self._mcap.add_message(channel_id, log_time_ns, data,
                               log_time_ns if publish_time_ns is None else publish_time_ns, sequence)

    def flush(self) -> None:
        """Close the chunk in progress now (if it has messages) and hand it to the OS.

        Bounds what a crash can lose at low message rates; costs compression ratio if called often.
        """
        self._mcap.flush()

    def close(self) -> None:
        """Write the last chunk, indexes, statistics and summary, and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.finish()
        finally:
            self._file.close()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
