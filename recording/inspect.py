"""`steerstack inspect FILE [FILE ...]`: what a recording holds, and whether it can be trusted.

Prints the run's metadata, then one row per raw key: schema, messages, rate,
largest gap, the recorder's own count (from the files it finished), and the
drops seen in the publishers' gap-free header sequence numbers (published =
last - first + 1 per run, dropped = published - recorded); then the derived
Foxglove viz topics with their counts; the duration; per file whether it
was recovered from a killed writer and how much came back; then per vehicle
the e-brake response (recording/ebrake.py): each rising edge of the flag, its
latency to the first zero-velocity trajectory, and any moving trajectory
published while the flag stood. `--json`: the same as one JSON object.

One FILE that is the first of a rotated recording (`run.mcap`) is read with
its continuations (`run-001.mcap`, ...); several FILEs are read as given, in
order. Exit status: 0 readable and consistent, 1 the recorder's counts
disagree with a file, a publisher's sequence shows drops, or the e-brake
response has a safety defect (a moving trajectory under the flag, or a flag
that rose and fell with no zero-velocity trajectory), 2 unreadable.

Recordings of one run made on both sides (the vehicle's recorder and the
edge's, docs/deploy.md), each FILE one side with its rotated continuations
(recording/merge.py): `--merge OUT.mcap` writes one recording holding every
message once (the same (key, header.seq, payload) recorded on both sides is
kept once); `--compare` prints per key the messages on each side, those only
one side has, each side's largest gap and sequence drops, then the keys only
one side has (the vehicle-local ones) and, on the keys both record, each run
of messages one side lacks (a cut link: its source stamps and count). Exit
status of both: 0 done, 2 a file unreadable or the output present.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import msgspec

from recording.ebrake import LatencyStats, VehicleEbrake, ebrake_vehicles, read_and_analyze
from recording.merge import Comparison, compare, merge
from recording.readback import RecordingSummary, TopicSummary, recording_files, summary

_INFO_FIELDS = ("recording_path", "scenario", "scenario_path", "descriptor", "software_version", "git_describe",
                "command_line")


def _format_time(ns_text: str) -> str:
    try:
        return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(int(ns_text) / 1e9))
    except ValueError:
        return ns_text


def _table(rows: list[tuple[str, ...]], left: int = 2) -> list[str]:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) if i < left else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip()
            for r in rows]


def _is_viz(t: TopicSummary) -> bool:
    return t.schema_name.startswith("foxglove.")


def render(s: RecordingSummary) -> tuple[str, bool]:
    """The report text, and whether the files agree with the recorder's counts and show no drops."""
    lines = [f"file: {s.path}" + (f" (+{len(s.files) - 1} rotated)" if len(s.files) > 1 else "")]
    info = s.info
    for field in _INFO_FIELDS:
        if info.get(field):
            lines.append(f"{field}: {info[field]}")
    if info.get("start_time_ns"):
        lines.append(f"start_time: {_format_time(info['start_time_ns'])}")
    params = s.metadata.get("parameters", {})
    if params:
        lines.append(f"parameters: {', '.join(sorted(params))}")
    counts = s.recorder_counts
    viz_counts = s.viz_counts or {}
    mismatched = {key for f in s.files for key, _, _ in f.mismatches()}
    consistent = not mismatched
    rows = [("key", "schema", "messages", "rate_hz", "max_gap_s", "recorder_count", "seq_dropped")]
    for t in (t for t in s.topics if not _is_viz(t)):
        said = "-" if counts is None else str(counts.get(t.key, 0))
        if t.key in mismatched:
            said += " MISMATCH"
        dropped = t.dropped
        drops = "-" if dropped is None else str(dropped) + (f" ({t.restarts} restarts)" if t.restarts else "")
        if dropped:
            consistent = False
        rows.append((t.key, t.schema_name or "(none)", str(t.count), f"{t.rate_hz:.2f}", f"{t.max_gap_s:.3f}", said,
                     drops))
    for key in sorted((set(counts or {}) - {t.key for t in s.topics})):
        rows.append((key, "?", "0", "-", "-", f"{counts[key]} MISMATCH", "-"))
    lines += _table(rows)
    viz = [t for t in s.topics if _is_viz(t)]
    if viz:
        lines.append("viz topics (derived by the recorder, not counted above):")
        vrows = [("topic", "schema", "messages", "rate_hz", "recorder_count")]
        for t in viz:
            said = str(viz_counts.get(t.key, "-")) + (" MISMATCH" if t.key in mismatched else "")
            vrows.append((t.key, t.schema_name, str(t.count), f"{t.rate_hz:.2f}", said))
        lines += _table(vrows)
    raw_messages = sum(t.count for t in s.topics if not _is_viz(t))
    lines.append(f"topics: {len(s.topics) - len(viz)}  messages: {raw_messages}  viz messages: "
                 f"{s.message_count - raw_messages}  duration_s: {s.duration_s:.3f}")
    for f in s.files:
        rec = f.recovery
        name = f"{Path(f.path).name}: " if len(s.files) > 1 else ""
        if rec.recovered:
            lines.append(f"{name}recovered: yes ({rec.messages} messages from {rec.bytes_read} of {rec.file_bytes}"
                         f" bytes; {rec.error})")
        else:
            lines.append(f"{name}recovered: no (finished cleanly)")
    if counts is not None:
        lines.append("recorder counts: " + ("MISMATCH" if mismatched else "match"))
    if any(t.dropped for t in s.topics):
        lines.append("sequence drops: YES")
    return "\n".join(lines), consistent


def _ms(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _pcts(st: LatencyStats) -> str:
    return f"{_ms(st.p50_ms)} / {_ms(st.p99_ms)} / {_ms(st.max_ms)} ms"


def render_ebrake(reports: list[VehicleEbrake], t0_ns: int) -> list[str]:
    """The e-brake section: per vehicle a row per rising edge (times from `t0_ns`, the first log time)."""
    lines = []
    for r in reports:
        lines.append(f"e-brake {r.vehicle}: {len(r.edges)} rising edge(s) in {r.flags} flag messages, "
                     f"{r.trajectories} trajectories (latency: flag stamp -> first zero-velocity trajectory stamp; "
                     "log: the recorder's receipt of each)")
        if not r.edges:
            continue
        # moving_under_flag: those the vehicle would take [/ those planned before the planner heard, refused]
        rows = [("edge", "ebrake_seq", "at_s", "up_s", "stop_seq", "origin", "source", "latency_ms",
                 "log_latency_ms", "moving_under_flag")]
        for k, e in enumerate(r.edges, 1):
            up = "-" if e.fall_stamp_ns is None else f"{(e.fall_stamp_ns - e.stamp_ns) / 1e9:.2f}"
            stop = e.stop
            moving = str(len(e.overriding())) + (f"/{e.moving_before_heard}" if e.moving_before_heard else "")
            rows.append((str(k), str(e.ebrake_seq), f"{(e.log_time_ns - t0_ns) / 1e9:.3f}", up,
                         "none" if stop is None else str(stop.seq), "-" if stop is None else stop.origin,
                         "-" if stop is None else stop.source, _ms(e.latency_ms), _ms(e.log_latency_ms), moving))
        lines += ["  " + row for row in _table(rows, left=0)]
        lines.append(f"  latency p50 / p99 / max: {_pcts(r.latency)} (log time: {_pcts(r.log_latency)})")
        lines += [f"  DEFECT: {d}" for d in r.defects()]
    if reports:
        defects = any(r.defects() for r in reports)
        lines.append("e-brake: " + ("SAFETY DEFECT" if defects
                                    else "every edge stopped, nothing moving under the flag"))
    return lines


def as_json(s: RecordingSummary, reports: list[VehicleEbrake], consistent: bool) -> dict:
    """What `render` and `render_ebrake` print, as one JSON-ready object."""
    counts = s.recorder_counts

    def said(t: TopicSummary) -> int | None:  # the recorder's own count; None: it did not finish a file
        said = s.viz_counts if _is_viz(t) else counts
        return None if said is None else said.get(t.key, 0)

    topics = [{"key": t.key, "schema": t.schema_name, "messages": t.count, "rate_hz": t.rate_hz,
               "max_gap_s": t.max_gap_s, "viz": _is_viz(t), "recorder_count": said(t), "seq_dropped": t.dropped,
               "restarts": t.restarts} for t in s.topics]
    files = [{"path": f.path, **msgspec.to_builtins(f.recovery),
              "mismatches": [{"key": k, "in_file": n, "recorder_said": said} for k, n, said in f.mismatches()]}
             for f in s.files]
    return {
        "file": s.path, "info": s.info, "parameters": sorted(s.metadata.get("parameters", {})), "topics": topics,
        "duration_s": s.duration_s, "files": files,
        "recorder_counts_match": None if counts is None else not any(f.mismatches() for f in s.files),
        "sequence_drops": any(t.dropped for t in s.topics), "consistent": consistent,
        "ebrake": [msgspec.to_builtins(r) for r in reports],
        "ebrake_defects": [d for r in reports for d in r.defects()],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="steerstack inspect", description="summarise an MCAP recording")
    parser.add_argument("files", type=Path, nargs="+", metavar="FILE",
                        help="recording; one first file brings its rotated continuations along")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout instead of the report")
    both = parser.add_mutually_exclusive_group()
    both.add_argument("--merge", type=Path, metavar="OUT", help="merge the FILEs (one per side: vehicle, edge) "
                                                               "into OUT, every message once")
    both.add_argument("--compare", action="store_true", help="compare the FILEs (one per side) key by key")
    args = parser.parse_args(argv)
    if args.merge or args.compare:
        return _sides(args, parser)
    files = recording_files(args.files[0]) if len(args.files) == 1 else args.files
    try:
        s = summary(files)
    except OSError as exc:
        print(f"inspect: {exc}", file=sys.stderr)
        return 2
    unreadable = [f.path for f in s.files if f.recovery.recovered and f.recovery.messages == 0 and not f.counts
                  and f.recorder_counts is None]
    if unreadable and s.message_count == 0 and not s.metadata:
        print(f"inspect: {unreadable[0]}: not a readable MCAP file ({s.recovery.error})", file=sys.stderr)
        return 2
    text, consistent = render(s)
    reports = read_and_analyze(files, ebrake_vehicles(t.key for t in s.topics))
    if args.json:
        print(json.dumps(as_json(s, reports, consistent)))
    else:
        t0_ns = min((t.first_ns for t in s.topics), default=0)
        print("\n".join([text, *render_ebrake(reports, t0_ns)]))
    defects = any(r.defects() for r in reports)
    return 0 if consistent and not defects else 1


GAP_SHOWN_NS = 500_000_000  # --compare lists the runs one side lacks that span at least this (the rest summed)


def render_comparison(c: Comparison) -> str:
    """The --compare report: per key each side's count, only-here count, largest gap and drops."""
    names = [chr(ord("A") + i) for i in range(len(c.files))]
    lines = [f"{n}: {f}" for n, f in zip(names, c.files)]
    head = ["key", *(f"{n}_messages" for n in names), *(f"only_{n}" for n in names),
            *(f"{n}_max_gap_s" for n in names), *(f"{n}_seq_dropped" for n in names)]
    rows = [tuple(head)]
    show = lambda v, fmt="{}": "-" if v is None else fmt.format(v)  # noqa: E731
    for k in c.keys:
        rows.append((k.key, *map(str, k.counts), *map(str, k.only), *(show(g, "{:.3f}") for g in k.max_gap_s),
                     *(show(d) for d in k.seq_dropped)))
    lines += _table(rows, left=1)
    for n, keys in zip(names, c.only_keys):
        lines.append(f"keys only in {n}: {len(keys)}" + (f" ({', '.join(keys)})" if keys else ""))
    for i, n in enumerate(names):
        lines.append(f"messages only in {n}: {sum(k.only[i] for k in c.keys)}")
    t0 = min((k.first_ns for k in c.missing), default=0)
    shown = [m for m in c.missing if m.last_ns - m.first_ns >= GAP_SHOWN_NS]
    for m in sorted(shown, key=lambda m: (m.side, m.first_ns)):
        lines.append(f"missing in {names[m.side]}: {m.key} {m.messages} messages stamped "
                     f"+{(m.first_ns - t0) / 1e9:.3f} .. +{(m.last_ns - t0) / 1e9:.3f} s")
    rest = [m for m in c.missing if m not in shown]
    if rest:
        lines.append(f"and {len(rest)} shorter runs ({sum(m.messages for m in rest)} messages) missing on one side")
    return "\n".join(lines)


def _sides(args, parser: argparse.ArgumentParser) -> int:
    if len(args.files) < 2 or (args.compare and len(args.files) != 2):
        parser.error("--merge takes two or more FILEs and --compare two: one recording per side")
    sides = [recording_files(f) for f in args.files]
    missing = [str(f[0]) for f in sides if not f[0].exists()]
    if missing:
        print(f"inspect: {missing[0]}: no such file", file=sys.stderr)
        return 2
    try:
        if args.compare:
            c = compare(*sides)
            print(json.dumps(msgspec.to_builtins(c)) if args.json else render_comparison(c))
            return 0
        command = "steerstack inspect " + " ".join(str(f) for f in args.files) + f" --merge {args.merge}"
        r = merge(sides, args.merge, command_line=command)
    except (OSError, ValueError) as exc:  # an existing output, an unreadable input
        print(f"inspect: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(msgspec.to_builtins(r)))
    else:
        print(f"merged {' + '.join(map(str, r.read))} messages into {r.out}: {r.written} written, "
              f"{r.duplicates} recorded on more than one side")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
