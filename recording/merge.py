"""Recordings of one run made in several places (the vehicle's recorder and the edge's): merged into one,
or compared key by key (`steerstack inspect A.mcap B.mcap --merge OUT.mcap | --compare`).

A message is identified by (key, header.seq, payload): the same publication recorded on both sides is
one message, a publisher restart (its sequence starting again) or a liveliness change seen again later
is another. Identities are counted as multisets: when one side holds an identity n times and the other
m times, the merge keeps max(n, m) of them, each the copy received first (the sides are read together
in log-time order). So a liveliness drop only the edge saw (the link was cut) is kept, and a message
both recorded is written once. The merged file is written by the recorder's own core
(services/recorder/core.py), so it reads like any recording; the Foxglove viz topics are derived data
and are left out (`steerstack view` derives them again).
"""

from __future__ import annotations

import hashlib
import heapq
import shlex
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import msgspec

from recording.format import PARAMETERS_METADATA, RECORDING_METADATA
from recording.readback import TopicSummary, header_seq, open_records, read_metadata, summary

Identity = tuple[str, int | None, bytes]


class Raw(msgspec.Struct, frozen=True):
    """One raw message as recorded: what the merge writes again."""

    log_time_ns: int
    publish_time_ns: int
    key: str
    payload: bytes


def identity(key: str, payload: bytes) -> Identity:
    """(key, header.seq or None, a digest of the payload): equal for the same publication on any side."""
    return key, header_seq(payload), hashlib.blake2b(payload, digest_size=16).digest()


def is_viz(schema, key: str) -> bool:
    return (schema is not None and schema.encoding == "protobuf") or key.startswith("viz/")


def raw_messages(files: list[Path]) -> Iterator[Raw]:
    """The raw (non-viz) messages of one side's files, in order (each file in log-time order)."""
    for path in files:
        for schema, channel, message in open_records(path):
            if not is_viz(schema, channel.topic):
                yield Raw(message.log_time, message.publish_time, channel.topic, message.data)


def _tagged(side: int, files: list[Path]) -> Iterator[tuple[int, Raw]]:
    for m in raw_messages(files):
        yield side, m


class MergeResult(msgspec.Struct):
    out: str
    read: list[int]  # raw messages read per side
    written: int
    duplicates: int  # copies left out (the same message on another side)


def merge(sides: list[list[Path]], out: Path, command_line: str = "") -> MergeResult:
    """Write every raw message of the sides to `out` once (see the module doc). Raises FileExistsError when
    `out` exists (a recording is never overwritten)."""
    from services.recorder.core import Recorder, RecordingInfo  # the one writer of the format

    if out.exists():
        raise FileExistsError(f"{out}: file exists; a merge never overwrites a recording")
    metas = [read_metadata(files[0]) for files in sides]
    infos = [m.get(RECORDING_METADATA, {}) for m in metas]
    first = infos[0]
    starts = [int(i["start_time_ns"]) for i in infos if i.get("start_time_ns", "").isdigit()]
    info = RecordingInfo(
        start_time_ns=min(starts, default=0), software_version=first.get("software_version", "unknown"),
        command_line=command_line or "merge " + shlex.join(str(f[0]) for f in sides), scenario=first.get("scenario", ""),
        descriptor=first.get("descriptor", ""), recording_path=str(out), scenario_path=first.get("scenario_path", ""),
        git_describe=first.get("git_describe", ""))
    parameters = next((m[PARAMETERS_METADATA] for m in metas if m.get(PARAMETERS_METADATA)), {})
    rec = Recorder(out, info, parameters=parameters)
    seen = [dict() for _ in sides]  # per side: identity -> times read so far
    kept: dict[Identity, int] = {}  # identity -> copies written
    read = [0] * len(sides)
    written = 0
    try:
        for s, m in heapq.merge(*(_tagged(s, files) for s, files in enumerate(sides)),
                                key=lambda item: (item[1].log_time_ns, item[0])):
            read[s] += 1
            ident = identity(m.key, m.payload)
            n = seen[s][ident] = seen[s].get(ident, 0) + 1  # this is the side's n-th copy
            if n > kept.get(ident, 0):  # no other side's n-th copy came earlier
                kept[ident] = n
                rec.write(m.key, m.payload, m.log_time_ns, m.publish_time_ns)
                written += 1
    finally:
        rec.finish()
    return MergeResult(out=str(out), read=read, written=written, duplicates=sum(read) - written)


class KeyComparison(msgspec.Struct):
    key: str
    counts: list[int]  # messages per side
    only: list[int]  # per side: messages the other side does not have
    max_gap_s: list[float | None]  # per side: largest interval between its messages (None: absent)
    seq_dropped: list[int | None]  # per side: publisher sequence numbers missing (None: no headers / absent)


class Missing(msgspec.Struct):
    """Consecutive messages of a key, both sides record, that one side lacks (a cut link, a late start)."""

    key: str
    side: int  # the side that lacks them
    first_ns: int  # source stamps (publish times) of the first and the last of them
    last_ns: int
    messages: int


class Comparison(msgspec.Struct):
    files: list[str]
    keys: list[KeyComparison]
    only_keys: list[list[str]]  # per side: keys the other side does not have
    missing: list[Missing]  # on the keys both have, in the order of the side that has them


def compare(a: list[Path], b: list[Path]) -> Comparison:
    """Per raw key: each side's count, what only it has, its largest gap and its sequence drops; then the
    runs of messages one side lacks on the keys both record."""
    read = [[(m.key, m.publish_time_ns, identity(m.key, m.payload)) for m in raw_messages(files)] for files in (a, b)]
    counts = [Counter(ident for _, _, ident in side) for side in read]
    only: list[Counter] = [Counter(), Counter()]
    for s in (0, 1):
        for ident, n in counts[s].items():
            if n > counts[1 - s][ident]:
                only[s][ident[0]] += n - counts[1 - s][ident]
    topics: list[dict[str, TopicSummary]] = [
        {t.key: t for t in summary(files).topics if not t.schema_name.startswith("foxglove.")} for files in (a, b)]
    all_keys = sorted(set(topics[0]) | set(topics[1]))
    rows = [KeyComparison(
        key=k, counts=[t[k].count if k in t else 0 for t in topics], only=[o[k] for o in only],
        max_gap_s=[t[k].max_gap_s if k in t else None for t in topics],
        seq_dropped=[t[k].dropped if k in t else None for t in topics]) for k in all_keys]
    shared = set(topics[0]) & set(topics[1])
    missing = [run for s in (0, 1) for run in _missing_runs(read[1 - s], counts[s], shared, s)]
    only_keys = [sorted(set(t) - shared) for t in topics]
    return Comparison(files=[str(a[0]), str(b[0])], keys=rows, only_keys=only_keys, missing=missing)


def _missing_runs(has: list[tuple[str, int, Identity]], lacking: Counter, keys: set[str], side: int) -> list[Missing]:
    """Walk the messages one side has, in its order; per key, a run of those the other side lacks ends at the
    next one it has."""
    left = Counter(lacking)
    runs: dict[str, Missing] = {}
    out = []
    for key, stamp, ident in has:
        if key not in keys:
            continue
        if left[ident] > 0:
            left[ident] -= 1
            if key in runs:
                out.append(runs.pop(key))
        elif key in runs:
            run = runs[key]
            run.last_ns, run.messages = stamp, run.messages + 1
        else:
            runs[key] = Missing(key=key, side=side, first_ns=stamp, last_ns=stamp, messages=1)
    return out + list(runs.values())
