"""`steerstack replay FILE`: recompute, republish or diff a recording.

    --verify            recompute every local planner trajectory and status (and every SDF tile and
                        threat assessment, where the scenario is known) from the inputs they name and
                        compare them bit for bit; exit 1 on a mismatch or a missing input
    --publish           republish the recording on Zenoh at --rate x real time (0: as fast as possible)
    --against OTHER     diff two runs' trajectories, cost terms and completion; exit 1 if they differ

The mission manager is not replayed: its FSM reads the global planner's plan
replies and liveliness changes and runs on its own timer ticks, and none of
those is on the bus as a sample, so a recording does not hold its inputs.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable
from pathlib import Path

from common import keys, logs
from common.bus import Bus, BusConfig
from common.config import ConfigError, load_toml
from common.scenario import load_scenario
from recording.format import RECORDING_METADATA
from recording.readback import read_metadata
from replay.diff import MATCH_MODES, diff_vehicle, render
from replay.index import MissingInput, RecordingIndex
from replay.planner import Check, PlannerReplay
from replay.publish import SERVICE_INPUTS, republish, wanted_topics
from replay.threat import ThreatReplay
from services.threat import registry as threat_registry
from services.threat.core import ThreatParams
from services.threat.core.model import ThreatModel

KIND_NAMES = {"trajectory": "trajectory cycles", "status": "statuses", "sdf": "sdf tiles",
              "assessment": "assessments (severity, danger, forward distance, obstacle)"}


class Tally:
    """Checks per (vehicle, kind): how many, how many matched, the first mismatch."""

    def __init__(self) -> None:
        self.counts: dict[tuple[str, str], list[int]] = {}
        self.first: dict[tuple[str, str], Check] = {}

    def add(self, checks: Iterable[Check]) -> None:
        for c in checks:
            n = self.counts.setdefault((c.vehicle, c.kind), [0, 0])
            n[0] += 1
            if c.difference is None:
                n[1] += 1
            else:
                self.first.setdefault((c.vehicle, c.kind), c)

    def checked(self, vehicle: str, kind: str) -> int:
        return self.counts.get((vehicle, kind), [0, 0])[0]


def threat_model(args, path: Path, index: RecordingIndex, vehicle: str) -> tuple[ThreatModel | None, str]:
    """The threat implementation the recording was made with, or None and why it cannot be rebuilt.

    The vehicle's recorded ThreatConfig names the implementation, its parameters and its model file's hash;
    a recording from before ThreatConfig existed is the baseline, with `--threat-params` if given."""
    scenario = args.scenario or read_metadata(path).get(RECORDING_METADATA, {}).get("scenario", "")
    if not scenario:
        return None, "no scenario in the recording's metadata (pass --scenario)"
    configs = index.messages(keys.THREAT_CONFIG, vehicle)
    try:
        if configs:
            return threat_registry.from_config(configs[0].message, load_scenario(scenario)), ""
        params = load_toml(args.threat_params, ThreatParams) if args.threat_params else ThreatParams()
        return threat_registry.from_scenario(args.threat, load_scenario(scenario), params), ""
    except ConfigError as exc:
        return None, str(exc)


def verify(args) -> int:
    t_start = time.perf_counter()
    index = RecordingIndex.read(args.file)
    t_read = time.perf_counter()
    vehicles = args.vehicle or index.vehicles()
    if not vehicles:
        print(f"replay: {args.file}: no Trajectory messages recorded", file=sys.stderr)
        return 1
    tally, missing, skipped = Tally(), [], {}
    for v in vehicles:
        model, why_not = threat_model(args, args.file, index, v) if not args.no_threat else (None, "--no-threat")
        try:
            tally.add(PlannerReplay(index, v).checks())
        except MissingInput as exc:
            missing.append(f"vehicle {v} local planner: {exc}")
        threat = ThreatReplay(index, v, model) if model is not None else None
        skipped[v] = threat.why_not() if threat is not None else why_not
        if not skipped[v]:
            try:
                tally.add(threat.checks())
            except MissingInput as exc:
                missing.append(f"vehicle {v} threat: {exc}")
    t_end = time.perf_counter()

    print(f"replay --verify {args.file}")
    for v in vehicles:
        for kind, label in KIND_NAMES.items():
            if (v, kind) in tally.counts:
                checked, matched = tally.counts[(v, kind)]
                print(f"vehicle {v}: {label}: {checked} checked, {matched} match")
        if skipped[v]:
            print(f"vehicle {v}: threat: not replayed: {skipped[v]}")
    print("mission manager: not replayed: its inputs (plan replies, liveliness, timer ticks) are not on the bus")
    for (v, kind), c in tally.first.items():
        print(f"FIRST MISMATCH vehicle {v} {kind} {c.cycle} ({kind} seq {c.seq}, logged "
              f"+{(c.log_ns - index.first_ns) / 1e9:.3f} s): {c.difference.describe()}")
    for m in missing:
        print(f"MISSING INPUT {m}")
    duration, wall = index.duration_s, t_end - t_start
    print(f"recording {duration:.1f} s; replay {wall:.2f} s wall (read {t_read - t_start:.2f} s, "
          f"recompute {t_end - t_read:.2f} s): {duration / wall:.1f}x real time")
    cycles = sum(tally.checked(v, "trajectory") for v in vehicles)
    ok = not tally.first and not missing and cycles > 0
    print("verify: " + ("all match" if ok else "FAILED"))
    return 0 if ok else 1


def publish(args) -> int:
    try:
        cfg = BusConfig(mode=args.mode, connect=args.connect, listen=args.listen or ["tcp/127.0.0.1:0"])
    except ValueError as exc:
        print(f"replay: bad bus configuration: {exc}", file=sys.stderr)
        return 2
    bus = Bus(cfg, logs.get("replay"))
    try:
        time.sleep(args.start_delay_s)  # let subscribers connect before the first sample
        t0 = time.perf_counter()
        sent = republish(bus, args.file, args.rate, wanted_topics(args.services), args.vehicle)
        wall = time.perf_counter() - t0
    finally:
        bus.close()
    for key in sorted(sent):
        print(f"{key}: {sent[key]}")
    print(f"republished {sum(sent.values())} messages in {wall:.2f} s")
    return 0


def against(args) -> int:
    a, b = RecordingIndex.read(args.file), RecordingIndex.read(args.against)
    vehicles = args.vehicle or sorted(set(a.vehicles()) | set(b.vehicles()))
    print(f"replay {args.file} (A) --against {args.against} (B), pairs by {args.match}")
    identical = True
    for v in vehicles:
        d = diff_vehicle(a, b, v, args.match)
        identical &= d.identical
        print("\n".join(render(d, a, b)))
    print("runs " + ("identical" if identical else "differ"))
    return 0 if identical else 1


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack replay", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", type=Path, help="MCAP recording")
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument("--verify", action="store_true", help="recompute and compare bit for bit")
    mode.add_argument("--publish", action="store_true", help="republish on Zenoh")
    mode.add_argument("--against", type=Path, metavar="OTHER", help="diff against another recording")
    p.add_argument("--vehicle", action="append", default=[], help="only this vehicle (repeatable; default all)")
    g = p.add_argument_group("--verify")
    g.add_argument("--scenario", help="scenario of the run, for the threat replay (default: the recording's)")
    g.add_argument("--threat", default=threat_registry.DEFAULT,
                   help="the threat implementation of a recording without a ThreatConfig (default baseline)")
    g.add_argument("--threat-params", type=Path,
                   help="ThreatParams TOML the threat service ran with (recordings without a ThreatConfig only)")
    g.add_argument("--no-threat", action="store_true", help="replay the local planner only")
    g = p.add_argument_group("--publish")
    g.add_argument("--rate", type=float, default=1.0, help="x real time; 0 = as fast as possible (default 1)")
    g.add_argument("--services", action="append", default=[], choices=sorted(SERVICE_INPUTS),
                   help="republish only this service's inputs (repeatable)")
    g.add_argument("--mode", choices=["peer", "client"], default="peer")
    g.add_argument("--connect", action="append", default=[], help="Zenoh endpoint, e.g. tcp/127.0.0.1:7447")
    g.add_argument("--listen", action="append", default=[], help="Zenoh listen endpoint")
    g.add_argument("--start-delay-s", type=float, default=1.0, help="wait for subscribers before the first sample")
    g = p.add_argument_group("--against")
    g.add_argument("--match", choices=MATCH_MODES, default="cycle",
                   help="pair cycles by order, or by the state they were planned from")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logs.configure("warning")
    for v in args.vehicle:
        keys.check_id(v)
    if args.publish and args.rate < 0:
        print(f"replay: --rate={args.rate} must be >= 0", file=sys.stderr)
        return 2
    try:
        if args.verify:
            return verify(args)
        if args.publish:
            return publish(args)
        return against(args)
    except OSError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    except ConfigError as exc:
        print(f"replay: configuration error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
