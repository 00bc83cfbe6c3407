"""Read a recording back: decoded messages, metadata, and a per-topic summary.

A cleanly finished file is read through its summary and index
(`mcap.reader.make_reader`). A file whose writer was killed has no summary or
footer, so `make_reader` cannot read it; then the records are streamed from
the start with `mcap.stream_reader.StreamReader` and everything up to the
first incomplete record (the chunk that was open) is recovered. `Recovery`
says which of the two happened and how much was read.

Messages decode with the type named by the channel's schema
(`common.schemas.MESSAGE_TYPES`); unknown fields are ignored (schema
evolution), and a payload that does not decode, or has no known schema, comes
back as raw bytes.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import NamedTuple

import msgspec
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import MCAP0_MAGIC

from common import schemas
from services.recorder.core import COUNTS_METADATA, RECORDING_METADATA

# What a truncated file raises while it is streamed (cut inside a record or a chunk).
_TRUNCATION_ERRORS = (McapError, struct.error, zstandard.ZstdError, ValueError, EOFError, OSError)


class RecordedMessage(NamedTuple):
    key: str
    schema_name: str  # "" on a schemaless channel
    log_time_ns: int
    publish_time_ns: int
    message: msgspec.Struct | bytes  # bytes when the schema is unknown or the payload does not decode


class Recovery(msgspec.Struct):
    """How a file was read: `recovered` is True when its writer never finished it."""

    recovered: bool = False
    messages: int = 0  # messages read
    bytes_read: int = 0  # up to the end of the last complete record
    file_bytes: int = 0
    error: str = ""  # why the clean read failed / where the stream stopped


class TopicSummary(msgspec.Struct):
    key: str
    schema_name: str
    count: int
    first_ns: int
    last_ns: int
    max_gap_s: float  # largest interval between consecutive messages (log time)

    @property
    def rate_hz(self) -> float:
        span_s = (self.last_ns - self.first_ns) / 1e9
        return (self.count - 1) / span_s if self.count > 1 and span_s > 0 else 0.0


class RecordingSummary(msgspec.Struct):
    path: str
    topics: list[TopicSummary]
    metadata: dict[str, dict[str, str]]
    recovery: Recovery

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics)

    @property
    def duration_s(self) -> float:
        if not self.topics:
            return 0.0
        return (max(t.last_ns for t in self.topics) - min(t.first_ns for t in self.topics)) / 1e9

    @property
    def recorder_counts(self) -> dict[str, int] | None:
        """Counts the recorder wrote at finish; None for a recovered file."""
        raw = self.metadata.get(COUNTS_METADATA)
        return None if raw is None else {k: int(v) for k, v in raw.items()}

    @property
    def info(self) -> dict[str, str]:
        return self.metadata.get(RECORDING_METADATA, {})


def _indexed_reader(f):
    """The summary-based reader of a finished file, or None and why the file is not finished."""
    # A killed writer never wrote the footer and closing magic; checking them first keeps
    # make_reader from parsing a garbage "footer" (whose length field may ask for gigabytes).
    unfinished = "no closing magic: the writer did not finish"
    if f.seek(0, io.SEEK_END) < 2 * len(MCAP0_MAGIC):
        return None, unfinished
    f.seek(-len(MCAP0_MAGIC), io.SEEK_END)
    if f.read() != MCAP0_MAGIC:
        return None, unfinished
    f.seek(0)
    try:
        reader = make_reader(f)
        if reader.get_summary() is None:
            return None, "no summary section"
        return reader, ""
    except _TRUNCATION_ERRORS as exc:
        return None, str(exc) or type(exc).__name__


def _stream_records(f, recovery: Recovery) -> Iterator[Schema | Channel | Message | Metadata]:
    """Records in file order until the first incomplete one (the chunk a killed writer had open)."""
    f.seek(0)
    records = StreamReader(f, record_size_limit=recovery.file_bytes or None).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except _TRUNCATION_ERRORS as exc:
            recovery.error += f"; stream stopped at byte {recovery.bytes_read}: {str(exc) or type(exc).__name__}"
            return
        # Chunk contents come out only once the whole chunk was read, so this is a safe resume point.
        recovery.bytes_read = f.tell()
        yield record


def open_records(
    path: str | Path, recovery: Recovery | None = None
) -> Iterator[tuple[Schema | None, Channel, Message]]:
    """(schema, channel, message) of every readable message; log-time order when the file is indexed.

    `recovery`, if given, is filled in while the file is read.
    """
    recovery = recovery if recovery is not None else Recovery()
    path = Path(path)
    recovery.file_bytes = path.stat().st_size
    with path.open("rb") as f:
        reader, why = _indexed_reader(f)
        if reader is not None:
            for item in reader.iter_messages(log_time_order=True):
                recovery.messages += 1
                yield item
            recovery.bytes_read = recovery.file_bytes
            return
        recovery.recovered = True
        recovery.error = f"not finished ({why})"
        schemas_by_id: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        for record in _stream_records(f, recovery):
            if isinstance(record, Schema):
                schemas_by_id[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message) and record.channel_id in channels:
                channel = channels[record.channel_id]
                recovery.messages += 1
                yield schemas_by_id.get(channel.schema_id), channel, record


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """Metadata records by name (a recovered file has "recording" but no "recorder_counts")."""
    path = Path(path)
    with path.open("rb") as f:
        reader, _ = _indexed_reader(f)
        if reader is not None:
            return {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        records = _stream_records(f, Recovery(file_bytes=path.stat().st_size))
        return {r.name: dict(r.metadata) for r in records if isinstance(r, Metadata)}


def decode_message(schema: Schema | None, data: bytes) -> msgspec.Struct | bytes:
    type_ = schemas.MESSAGE_TYPES.get(schema.name) if schema is not None else None
    if type_ is None:
        return data
    try:
        return schemas.decode(data, type_)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return data


def read_messages(
    path: str | Path, topics: Iterable[str] | None = None, recovery: Recovery | None = None
) -> Iterator[RecordedMessage]:
    """Every message (optionally only on `topics`, exact keys), decoded."""
    wanted = None if topics is None else set(topics)
    for schema, channel, message in open_records(path, recovery):
        if wanted is not None and channel.topic not in wanted:
            continue
        yield RecordedMessage(
            key=channel.topic,
            schema_name=schema.name if schema is not None else "",
            log_time_ns=message.log_time,
            publish_time_ns=message.publish_time,
            message=decode_message(schema, message.data),
        )


def summary(path: str | Path) -> RecordingSummary:
    """Per-key counts, first/last log time and largest gap; metadata; how the file was read."""
    recovery = Recovery()
    acc: dict[str, list] = {}  # key -> [schema, count, first, last, previous, max_gap_ns]
    for schema, channel, message in open_records(path, recovery):
        t = message.log_time
        a = acc.get(channel.topic)
        if a is None:
            acc[channel.topic] = [schema.name if schema else "", 1, t, t, t, 0]
            continue
        a[1] += 1
        a[5] = max(a[5], t - a[4])
        a[2], a[3], a[4] = min(a[2], t), max(a[3], t), t
    topics = [
        TopicSummary(key=k, schema_name=a[0], count=a[1], first_ns=a[2], last_ns=a[3], max_gap_s=a[5] / 1e9)
        for k, a in sorted(acc.items())
    ]
    return RecordingSummary(path=str(path), topics=topics, metadata=read_metadata(path), recovery=recovery)
