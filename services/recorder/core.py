"""Recorder core: bus traffic -> one MCAP file (DESIGN.md, Zenoh/MCAP facts).

Pure logic over plain inputs: `write(key, payload, log_ns)` appends one
received sample. No Zenoh here; the shell feeds this object from ONE writer
thread (the mcap Writer has no locking).

File layout choices:
- one channel per key expression, message encoding "json" (the wire encoding);
- the message's JSON Schema per channel (encoding "jsonschema", root object
  inline so Foxglove reads it); a key that is not in `common.keys` still gets
  recorded, on a schemaless channel;
- log time = receive time, publish time = the header's `stamp_ns` (the source
  stamp) when the payload has one, else the receive time;
- zstd chunks of `chunk_size_bytes` (256 KiB by default): a writer killed
  before `finish()` loses at most the open chunk;
- metadata "recording" at start (scenario, descriptor, version, start time,
  command line) and "recorder_counts" (messages per key) at finish.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import msgspec
from mcap.writer import CompressionType, Writer
from msgspec import Meta

from common import keys, schemas

RECORDING_METADATA = "recording"
COUNTS_METADATA = "recorder_counts"
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
PROFILE = "steerstack"


class RecorderParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    # Small chunks bound what a SIGKILL loses; large ones compress better.
    chunk_size_bytes: Annotated[int, Meta(ge=4 * 1024, le=64 * 1024 * 1024)] = 256 * 1024


class RecordingInfo(msgspec.Struct, frozen=True):
    """What the file says about the run that made it (metadata "recording")."""

    start_time_ns: int
    software_version: str
    command_line: str
    scenario: str = ""  # name or path as given to the stack
    descriptor: str = ""  # deployment descriptor path

    def as_metadata(self) -> dict[str, str]:
        return {name: str(value) for name, value in msgspec.structs.asdict(self).items()}


class _StampOnly(msgspec.Struct):
    stamp_ns: int


class _Stamped(msgspec.Struct):
    """Just enough of a message to find its source stamp; everything else is skipped."""

    header: _StampOnly


_stamp_decoder = msgspec.json.Decoder(_Stamped)


def header_stamp_ns(payload: bytes) -> int | None:
    """The message header's stamp_ns, or None when the payload has none."""
    try:
        return _stamp_decoder.decode(payload).header.stamp_ns
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None


def schema_name_of(key: str) -> str | None:
    """The message type recorded on `key`, if the key is one of ours with a single schema."""
    topic = keys.topic_of(key)
    if topic is None or topic.schema not in schemas.MESSAGE_TYPES:
        return None  # unknown key, or a query ("PlanRequest -> PlanReply")
    return topic.schema


class Recorder:
    """An open MCAP file; `write` each sample, then `finish` once."""

    def __init__(self, path: Path, info: RecordingInfo, params: RecorderParams = RecorderParams()) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("xb")  # never overwrite an earlier run
        self._writer = Writer(self._file, chunk_size=params.chunk_size_bytes, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=f"steerstack-recorder {info.software_version}")
        self._writer.add_metadata(RECORDING_METADATA, info.as_metadata())
        self._schema_ids: dict[str, int] = {}
        self._channel_ids: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.finished = False

    def write(self, key: str, payload: bytes, log_ns: int, publish_ns: int | None = None) -> None:
        """Append one sample received at `log_ns`; `publish_ns` overrides the header stamp."""
        if self.finished:
            raise RuntimeError("recorder already finished")
        channel_id = self._channel_ids.get(key)
        if channel_id is None:
            channel_id = self._channel_ids[key] = self._register_channel(key)
        if publish_ns is None:
            publish_ns = header_stamp_ns(payload)
        sequence = self.counts.get(key, 0)
        self._writer.add_message(
            channel_id,
            log_time=log_ns,
            data=payload,
            publish_time=log_ns if publish_ns is None else publish_ns,
            sequence=sequence,
        )
        self.counts[key] = sequence + 1

    def flush(self) -> None:
        """Push finished chunks to the OS (call when idle) so a killed process leaves them on disk."""
        self._file.flush()

    def finish(self) -> dict[str, int]:
        """Write the counts, the summary and the message index; close the file."""
        if self.finished:
            return dict(self.counts)
        self._writer.add_metadata(COUNTS_METADATA, {k: str(n) for k, n in sorted(self.counts.items())})
        self._writer.finish()
        self._file.close()
        self.finished = True
        return dict(self.counts)

    def _register_channel(self, key: str) -> int:
        name = schema_name_of(key)
        schema_id = 0  # mcap: 0 means schemaless
        if name is not None:
            schema_id = self._schema_ids.get(name, 0)
            if schema_id == 0:
                data = msgspec.json.encode(schemas.json_schema(schemas.MESSAGE_TYPES[name]))
                schema_id = self._schema_ids[name] = self._writer.register_schema(name, SCHEMA_ENCODING, data)
        return self._writer.register_channel(key, MESSAGE_ENCODING, schema_id)
