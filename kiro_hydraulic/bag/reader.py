"""Reading MCAP bags back: the raw CDR bytes of each message (summaries decode them with the topic
table's decoders), or messages decoded by ``mcap_ros2`` (tests, any message type)."""

from collections.abc import Iterable, Iterator
from os import PathLike
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory


def read_messages(path: str | PathLike, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[str, str, int, int, Any]]:
    """Yield ``(topic, schema_name, log_time_ns, publish_time_ns, decoded_msg)`` in log-time order.

    ``topics`` restricts the output to those topics. Decoded messages are ``mcap_ros2`` dynamic
    objects with the ROS field names as attributes.
    """
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            yield channel.topic, schema.name, message.log_time, message.publish_time, decoded


def read_raw(path: str | PathLike, topics: Iterable[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield ``(topic, schema_name, log_time_ns, cdr_bytes)`` in log-time order (``topics``: only those)."""
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=topics):
            yield channel.topic, schema.name if schema is not None else "", message.log_time, message.data


def topic_counts(path: str | PathLike) -> dict[str, int]:
    """Messages per topic, from the bag's summary statistics (topics without messages count 0).

    Raises:
        ValueError: the bag has no summary statistics (e.g. its writer was never closed).
    """
    with open(path, "rb") as f:
        try:
            summary = make_reader(f).get_summary()
        except McapError as err:  # no footer: the writer never finished the file
            raise ValueError(f"{path}: no summary ({err}); was the bag closed?") from err
    if summary is None or summary.statistics is None:
        raise ValueError(f"{path}: no summary statistics")
    counts = summary.statistics.channel_message_counts
    return {channel.topic: counts.get(channel_id, 0) for channel_id, channel in summary.channels.items()}


def read_metadata(path: str | PathLike, name: str) -> dict[str, str] | None:
    """The first MCAP Metadata record called ``name`` (None if the bag has none)."""
    with open(path, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == name:
                return dict(record.metadata)
    return None
