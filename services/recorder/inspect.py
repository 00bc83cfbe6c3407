"""`steerstack inspect FILE`: what a recording holds, and whether it can be trusted.

Prints the run's metadata, then one row per key (schema, messages, rate,
largest gap, and the recorder's own count where the file was finished), the
duration, and whether the file was recovered from a killed writer.
Exit status: 0 readable, 1 the recorder's counts disagree with the file,
2 unreadable.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from services.recorder.readback import RecordingSummary, summary


def _format_time(ns_text: str) -> str:
    try:
        return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(int(ns_text) / 1e9))
    except ValueError:
        return ns_text


def render(s: RecordingSummary) -> tuple[str, bool]:
    """The report text, and whether the file agrees with the recorder's counts."""
    lines = [f"file: {s.path}"]
    info = s.info
    for field in ("scenario", "descriptor", "software_version", "command_line"):
        if info.get(field):
            lines.append(f"{field}: {info[field]}")
    if info.get("start_time_ns"):
        lines.append(f"start_time: {_format_time(info['start_time_ns'])}")
    counts = s.recorder_counts
    rows = [("key", "schema", "messages", "rate_hz", "max_gap_s", "recorder_count")]
    consistent = True
    for t in s.topics:
        expected = "-" if counts is None else str(counts.get(t.key, 0))
        if counts is not None and counts.get(t.key, 0) != t.count:
            consistent = False
            expected += " MISMATCH"
        rows.append((t.key, t.schema_name or "(none)", str(t.count), f"{t.rate_hz:.2f}", f"{t.max_gap_s:.3f}", expected))
    if counts is not None:
        for key in sorted(set(counts) - {t.key for t in s.topics}):
            consistent = False
            rows.append((key, "?", "0", "-", "-", f"{counts[key]} MISMATCH"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        lines.append("  ".join(cell.ljust(w) if i < 2 else cell.rjust(w) for i, (cell, w) in enumerate(zip(r, widths))))
    lines.append(f"topics: {len(s.topics)}  messages: {s.message_count}  duration_s: {s.duration_s:.3f}")
    rec = s.recovery
    if rec.recovered:
        lines.append(
            f"recovered: yes ({rec.messages} messages from {rec.bytes_read} of {rec.file_bytes} bytes; {rec.error})"
        )
    else:
        lines.append("recovered: no (finished cleanly)")
    if counts is not None:
        lines.append("recorder counts: " + ("match" if consistent else "MISMATCH"))
    return "\n".join(lines), consistent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="steerstack inspect", description="summarise an MCAP recording")
    parser.add_argument("file", type=Path)
    args = parser.parse_args(argv)
    try:
        s = summary(args.file)
    except OSError as exc:
        print(f"inspect: {args.file}: {exc}", file=sys.stderr)
        return 2
    if s.recovery.recovered and s.recovery.messages == 0 and not s.metadata:
        print(f"inspect: {args.file}: not a readable MCAP file ({s.recovery.error})", file=sys.stderr)
        return 2
    text, consistent = render(s)
    print(text)
    return 0 if consistent else 1


if __name__ == "__main__":
    raise SystemExit(main())
