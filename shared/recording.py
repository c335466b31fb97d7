"""The project's own recording format: an MCAP file of bus messages, msgpack-encoded, one channel per topic.

MCAP (the `mcap` package) is the log container robotics tools read (Foxglove, ros2 bag); each
channel is a mimic topic (``capture/skeleton``, ``nao/state`` …) with message encoding
``msgpack`` and the model's JSON schema attached, so a file is self-describing. ``mimic record``
and the simulation's state log write it; capture-replay reads the skeleton channel back.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from shared import codec
from shared.errors import DecodeError, RecordingError
from shared.keys import TOPICS
from shared.messages import Message

MESSAGE_ENCODING = "msgpack"
PROFILE = "mimic"


class LoggedMessage(NamedTuple):
    topic: str
    log_time_s: float
    message: Message


class RecordingWriter:
    """Append bus messages to an MCAP file; usable as a context manager."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library="mimic")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self.count = 0

    def _channel(self, topic: str, model: type[Message]) -> int:
        if topic not in self._channels:
            sid = self._schemas.get(model.schema_id())
            if sid is None:
                sid = self._writer.register_schema(
                    name=model.schema_id(), encoding="jsonschema", data=json.dumps(model.model_json_schema()).encode()
                )
                self._schemas[model.schema_id()] = sid
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=sid)
        return self._channels[topic]

    def write(self, topic: str, message: Message, log_time_s: float | None = None) -> None:
        """Log ``message`` on ``topic`` (a key below the root, e.g. ``capture/skeleton``)."""
        expected = TOPICS.get(topic)
        if expected is not type(message):
            raise KeyError(f"topic {topic!r} carries {expected.__name__ if expected else 'nothing known'}, not {type(message).__name__}")
        channel = self._channel(topic, type(message))
        stamp_ns = int((message.header.stamp_s if log_time_s is None else log_time_s) * 1e9)
        self._writer.add_message(channel, log_time=stamp_ns, data=codec.encode(message), publish_time=stamp_ns, sequence=message.header.seq)
        self.count += 1

    def write_raw(self, topic: str, payload: bytes, log_time_s: float) -> None:
        """Log an already-encoded payload after checking it decodes as the topic's model."""
        model = TOPICS[topic]
        message = codec.decode(payload, model)
        channel = self._channel(topic, model)
        stamp_ns = int(log_time_s * 1e9)
        self._writer.add_message(channel, log_time=stamp_ns, data=payload, publish_time=stamp_ns, sequence=message.header.seq)
        self.count += 1

    def close(self) -> None:
        if not self._file.closed:
            self._writer.finish()
            self._file.close()

    def __enter__(self) -> "RecordingWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_messages(path: str | Path, topics: list[str] | None = None) -> Iterator[LoggedMessage]:
    """Messages of a recording in log-time order.

    Raises:
        RecordingError: not an MCAP file, an unknown topic, or a message that does not decode
            (naming the message's index in the file).
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            for index, (schema, channel, record) in enumerate(reader.iter_messages(topics=topics)):
                model = TOPICS.get(channel.topic)
                if model is None:
                    raise RecordingError(path, f"message {index}", f"unknown topic {channel.topic!r}")
                if channel.message_encoding != MESSAGE_ENCODING:
                    raise RecordingError(path, f"message {index}", f"encoding {channel.message_encoding!r}, expected msgpack")
                try:
                    message = codec.decode(record.data, model)
                except DecodeError as exc:
                    raise RecordingError(path, f"message {index} ({channel.topic})", str(exc)) from None
                yield LoggedMessage(channel.topic, record.log_time / 1e9, message)
    except RecordingError:
        raise
    except OSError as exc:
        raise RecordingError(path, "file", f"cannot read: {exc}") from None
    except Exception as exc:  # the mcap reader raises its own assorted errors on corrupt files
        raise RecordingError(path, "file", f"not a readable MCAP recording ({type(exc).__name__}: {exc})") from None
