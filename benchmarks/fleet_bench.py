"""`steerstack bench fleet --vehicles N --duration S [--json]`: how many vehicles one process per service serves.

The real services, one process each serving every vehicle (fleet mode, a repeated `--vehicle`), launched
through `deploy.launcher.Deployment` as `deploy/descriptors/fleet.toml` runs them (the safety loop at
real-time priority, the recorder in the background without Foxglove viz topics), on a generated fleet scenario: one straight lane per
vehicle, long enough to outlast the run, each vehicle with `--obstacles` pedestrians of its own walking
along beside it, and its neighbours in view. Every mission starts at once (`--autostart`); once every
vehicle's planner is driving, the bench measures for `--duration` seconds:

- missed cycles per vehicle and service, from the services' own header stamps (`vehicle_sim` state,
  `threat` assessment: the tile's stamp, `local_planner` status), as defined in benchmarks/README.md
  (`missed_cycles`); and each loop's own count (`loop_stats`, common/periodic.py) from its log;
- cycle times: the planner's `PlannerStatus.stage_ns` summed (its seven stages' wall time); for the
  threat, the stamp step from one vehicle to the next within a tick (one vehicle's cycle: the loop runs
  them one after another); each loop's whole tick over every vehicle;
- CPU share per process: utime + stime from /proc/<pid>/stat at both ends of the window;
- runqueue wait per process: the time its threads were runnable but not running (the second field of
  /proc/<pid>/task/<tid>/schedstat, summed over its threads) over the window, in cores like the CPU share.
  A loop's tick is its own CPU time, the time it waits runnable for a core (preempted, or woken and not
  yet run) and the time it sleeps (the GIL, a lock): a tail that comes with a runqueue wait is the
  scheduler's, not the work's (docs/deploy.md, "How many vehicles per core").

The arithmetic (missed cycles, /proc parsing, CPU share) is pure and tested (tests/unit/test_fleet_bench.py);
no test asserts a timing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import msgspec
import numpy as np

from common import keys, logs
from common.schemas import Header

# The streams whose stamps show each service's cycles: (service, topic, period in s).
STREAMS = (("vehicle_sim", keys.STATE, 1 / 50), ("threat", keys.THREAT, 1 / 10),
           ("local_planner", keys.PLANNER_STATUS, 1 / 10))
LANE_SPACING_M = 3.0  # the reservation's swept width of an AMR is 1.4 m: neighbours' routes never touch
MARGIN_M = 3.0
START_WAIT_S = 180.0  # numba kernels load (or compile) at start


# -- the arithmetic (pure) ------------------------------------------------------------------


def missed_cycles(stamps_ns: list[int], period_ns: int, start_ns: int, end_ns: int) -> int:
    """Cycles of one stream missed in the window [start_ns, end_ns).

    The stream's slots are periods laid from its first stamp in the window, that stamp in the middle of
    its slot: slot k is [first + (k - 1/2) period, first + (k + 1/2) period), for every slot that ends by
    end_ns. A slot with no stamp is a missed cycle. So jitter under half a period costs nothing; a
    cycle more than half a period late between two on time empties its slot (and doubles the next); one
    more than a period late always empties one; a loop slower than its rate empties one per period it
    loses; a stream that stops misses every slot after. No stamp in the window: every period is missed.
    """
    if period_ns <= 0 or end_ns <= start_ns:
        raise ValueError(f"period_ns {period_ns} must be > 0 and the window [{start_ns}, {end_ns}) not empty")
    inside = sorted(s for s in stamps_ns if start_ns <= s < end_ns)
    if not inside:
        return (end_ns - start_ns) // period_ns
    first = inside[0]
    origin = first - period_ns // 2
    slots = (end_ns - origin) // period_ns
    filled = {(s - origin) // period_ns for s in inside}
    return slots - len({k for k in filled if k < slots})


def max_gap_ns(stamps_ns: list[int], start_ns: int, end_ns: int) -> int:
    """The longest time between consecutive stamps in the window (0 with fewer than two)."""
    inside = sorted(s for s in stamps_ns if start_ns <= s < end_ns)
    return max((b - a for a, b in zip(inside, inside[1:])), default=0)


def proc_cpu_ticks(stat_text: str) -> int:
    """utime + stime (clock ticks) from the text of /proc/<pid>/stat.

    The command name (field 2) is in parentheses and may itself hold spaces or parentheses, so fields
    are counted after the last ')': utime and stime are fields 14 and 15 of the whole line.
    """
    rest = stat_text[stat_text.rindex(")") + 2:].split()
    return int(rest[11]) + int(rest[12])  # rest[0] is field 3 (state)


def schedstat_ns(text: str) -> tuple[int, int]:
    """(time on a CPU, time runnable waiting for one), ns, from the text of /proc/<pid>/task/<tid>/schedstat
    (its three fields: run time, runqueue wait, timeslices)."""
    run, wait = text.split()[:2]
    return int(run), int(wait)


def cpu_share(ticks_start: int, ticks_end: int, wall_s: float, clk_tck: int) -> float:
    """The fraction of one core a process used over `wall_s` seconds (1.0: one core fully busy)."""
    if wall_s <= 0 or clk_tck <= 0:
        raise ValueError(f"wall_s {wall_s} and clk_tck {clk_tck} must be > 0")
    return (ticks_end - ticks_start) / clk_tck / wall_s


def percentiles_ms(values_ns: list[int]) -> dict:
    if not values_ns:
        return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None}
    ms = np.asarray(values_ns, dtype=float) / 1e6
    return {"n": int(ms.size), "p50_ms": round(float(np.percentile(ms, 50)), 3),
            "p99_ms": round(float(np.percentile(ms, 99)), 3), "max_ms": round(float(ms.max()), 3)}


def within_tick_steps(stamps: dict[str, list[int]], order: list[str], period_ns: int) -> list[int]:
    """One vehicle's share of a fleet loop's tick: the stamp step from each vehicle to the next in `order`
    within the same tick (a step longer than half a period is not the same tick and is left out)."""
    steps = []
    for a, b in zip(order, order[1:]):
        later = np.asarray(sorted(stamps.get(b, [])), dtype=np.int64)
        if later.size == 0:
            continue
        for s in stamps.get(a, []):
            i = int(np.searchsorted(later, s))
            if i < later.size and 0 <= later[i] - s < period_ns // 2:
                steps.append(int(later[i] - s))
    return steps


# -- the world and the deployment ---------------------------------------------------------------


def lane_length_m(duration_s: float, speed_mps: float = 1.2, lead_s: float = 60.0) -> float:
    """A lane long enough that a vehicle at top speed is still on it after the start, the settling and the
    window (whole 10 m)."""
    return 10.0 * math.ceil(speed_mps * (duration_s + lead_s) / 10.0)


def fleet_scenario(vehicles: list[str], duration_s: float, obstacles: int) -> str:
    """A fleet scenario TOML (scenarios/README.md, "Fleet scenarios"): an open hall with one straight lane
    per vehicle, 3 m apart, each vehicle starting at its lane's west end with the lane as its mission.
    Each vehicle has `obstacles` pedestrians of its own, 1.5 m to either side of its lane (half-way to
    the next one) 5-9 m ahead; each waits until the vehicle comes within 4 m of it, then walks on along
    the lane at the vehicle's cruising speed (1 m/s), so they stay in its perception for the whole run.
    The routes never cross, so right of way holds nobody once every route is planned; the vehicles see
    each other (the neighbours 3 m and 6 m off are in perception too)."""
    length = lane_length_m(duration_s)
    ymax = LANE_SPACING_M * (len(vehicles) - 1)
    lines = [
        "# Generated by benchmarks/fleet_bench.py: one lane per vehicle.",
        'name = "fleet_bench"', 'vehicle = "warehouse_amr"', f"time_limit_s = {duration_s + 600:.0f}",
        "sdf_resolution_m = 0.05", "sdf_size_cells = 200", "inflation_m = 0.3", "",
        "[world]", f"bounds = [{-MARGIN_M}, {-MARGIN_M}, {length + MARGIN_M}, {ymax + MARGIN_M}]", "",
        "[noise]", 'profile = "indoor"', "", "[perception]", "range_m = 8.0", "rate_hz = 10.0",
    ]
    for k, v in enumerate(vehicles):
        y = LANE_SPACING_M * k
        lines += ["", "[[fleet]]", f'id = "{v}"', f"start = {{ x = 0.0, y = {y}, psi = 0.0 }}",
                  f'mission = {{ waypoints = [[0.0, {y}], [{length}, {y}]], context = "open_area_following" }}']
        for i in range(obstacles):
            x = 5.0 + 4.0 * (i // 2) / max(1, (obstacles - 1) // 2)
            side = y + (LANE_SPACING_M / 2 if i % 2 == 0 else -LANE_SPACING_M / 2)
            lines += ["", "[[fleet.actors]]", f'id = "p{i}"', 'kind = "pedestrian"', "radius_m = 0.3",
                      f"path = [[{x:.2f}, {side}], [{x + length:.2f}, {side}]]", "speed_mps = 1.0",
                      "trigger_distance_m = 4.0"]
    return "\n".join(lines) + "\n"


SERVICES = ("recorder", "vehicle_sim", "threat", "global_planner", "local_planner", "mission_manager")


FLEET_VIZ_HZ = 0.0  # the recorder's --viz-hz in deploy/descriptors/fleet.toml (docs/deploy.md, "Fleets")


def fleet_descriptor(vehicles: list[str], scenario: Path, services: tuple[str, ...] = SERVICES,
                     viz_hz: float = FLEET_VIZ_HZ) -> str:
    """A descriptor as deploy/descriptors/fleet.toml, one process per service for every vehicle; the
    mission manager starts each vehicle's mission itself; the recorder at `viz_hz` (fleet.toml's: none)."""
    extra = {"threat": "start_timeout_s = 120.0", "local_planner": "start_timeout_s = 180.0",
             "mission_manager": 'args = ["--autostart"]', "recorder": f'args = ["--viz-hz", "{viz_hz:g}"]'}
    scheduling = {"recorder": "background", "vehicle_sim": "realtime", "threat": "realtime",
                  "local_planner": "realtime"}
    lines = [f"vehicles = {json.dumps(vehicles)}", f"scenario = {json.dumps(str(scenario))}", 'name = "fleet_bench"',
             "", "[bus]", 'router = "tcp/127.0.0.1:0"', "start_router = true", 'mode = "peer"', "lease_ms = 1000"]
    for s in services:
        lines += ["", "[[process]]", f'name = "{s}"', f'module = "services.{s}"']
        if s in scheduling:
            lines.append(f'scheduling = "{scheduling[s]}"')
        if s in extra:
            lines.append(extra[s])
    return "\n".join(lines) + "\n"


# -- measuring ----------------------------------------------------------------------------------


class _Stamped(msgspec.Struct):
    header: Header


class _Perceived(msgspec.Struct):
    obstacles: list[msgspec.Raw]  # counted, not decoded


class _Status(msgspec.Struct):
    header: Header
    stage_ns: list[int]  # wall time per stage 1..7: their sum is the cycle's compute time
    active: bool
    reason: str


@dataclass
class Collected:
    """Raw samples as they arrive (the callback only appends: decoding waits until the run is over)."""

    samples: list[tuple[str, bytes]] = field(default_factory=list)
    active: set[str] = field(default_factory=set)  # vehicles whose planner reported active
    recording: bool = False


def _read_wait_ns(pid: int) -> dict[int, int] | None:
    """Runqueue wait (ns) of each thread of `pid`, by thread id (None: the process is gone)."""
    try:
        tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        return None
    out = {}
    for tid in tids:
        try:
            out[tid] = schedstat_ns(Path(f"/proc/{pid}/task/{tid}/schedstat").read_text())[1]
        except (OSError, ValueError):
            continue  # a thread that ended between the listing and the read
    return out


def wait_share(start: dict[int, int], end: dict[int, int], wall_s: float) -> float:
    """Runqueue wait of a process over `wall_s` seconds, in cores (1.0: one thread waiting all the time),
    over the threads alive at both ends (a thread that started or ended inside the window is left out)."""
    if wall_s <= 0:
        raise ValueError(f"wall_s {wall_s} must be > 0")
    return sum(end[t] - start[t] for t in start.keys() & end.keys()) / 1e9 / wall_s


def _read_ticks(pid: int) -> int | None:
    try:
        return proc_cpu_ticks(Path(f"/proc/{pid}/stat").read_text())
    except (OSError, ValueError, IndexError):
        return None


def loop_stats_in(log_text: str, start_ns: int, end_ns: int) -> list[dict]:
    """The `loop_stats` lines (common/periodic.py) of a process's log whose interval lies inside the window.

    Each line covers the ticks since the loop's line before it, so a line counts when that earlier line
    (the interval's start) is at or after `start_ns` and the line itself at or before `end_ns`: about the
    window less one reporting interval, never a tick from before or after it (the stop's line is after)."""
    previous: dict[str, int] = {}
    out = []
    for line in log_text.splitlines():
        if '"loop_stats"' not in line:
            continue
        try:
            rec = json.loads(line)
            ns = int(datetime.fromisoformat(rec["timestamp"].replace("Z", "+00:00")).timestamp() * 1e9)
        except (ValueError, KeyError, TypeError):
            continue
        began = previous.get(rec.get("loop"))
        previous[rec.get("loop")] = ns
        if began is not None and began >= start_ns and ns <= end_ns:
            out.append({**rec, "span_s": (ns - began) / 1e9})
    return out


def summarize_loops(stats: list[dict]) -> dict:
    """Per loop: the seconds covered, ticks and missed ticks summed, the median interval's p50, the worst
    interval's p99 and max."""
    by: dict[str, list[dict]] = {}
    for r in stats:
        by.setdefault(r["loop"], []).append(r)
    return {name: {"span_s": round(sum(r["span_s"] for r in rs), 1), "ticks": sum(r["ticks"] for r in rs),
                   "missed": sum(r["missed"] for r in rs),
                   "tick_p50_ms": float(np.median([r["tick_p50_ms"] for r in rs])),
                   "tick_p99_ms": max(r["tick_p99_ms"] for r in rs), "tick_max_ms": max(r["tick_max_ms"] for r in rs)}
            for name, rs in by.items()}


def run(n_vehicles: int, duration_s: float, obstacles: int, workdir: Path, services: tuple[str, ...] = SERVICES,
        viz_hz: float | None = None, settle_s: float = 3.0, progress=print) -> dict:
    from common.bus import Bus, BusConfig
    from deploy.descriptor import load_descriptor
    from deploy.launcher import Deployment, LaunchError

    vehicles = [f"v{i:02d}" for i in range(1, n_vehicles + 1)]
    scenario = workdir / "fleet_bench.toml"
    scenario.write_text(fleet_scenario(vehicles, duration_s, obstacles))
    desc_path = workdir / "fleet_bench_descriptor.toml"
    viz_hz = FLEET_VIZ_HZ if viz_hz is None else viz_hz  # the recorder's Foxglove viz rate (services/recorder)
    desc_path.write_text(fleet_descriptor(vehicles, scenario, services, viz_hz))

    def started(name: str, event: str, s: float) -> None:
        progress(f"  {event:8s} {name}" + (f" ({s:.1f} s)" if event == "alive" else ""))

    dep = Deployment(load_descriptor(desc_path), recordings_dir=workdir, on_progress=started)
    got = Collected()
    status_dec = msgspec.json.Decoder(_Status)

    def on_sample(sample) -> None:
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        if key.endswith("/local_planner/status") and len(got.active) < n_vehicles:
            st = status_dec.decode(payload)
            if st.active:
                got.active.add(st.header.vehicle)
        if got.recording:
            got.samples.append((key, payload))

    result: dict = {"vehicles": n_vehicles, "duration_s": duration_s, "obstacles": obstacles,
                    "lane_m": lane_length_m(duration_s), "cpus": os.cpu_count(), "services": list(services)}
    try:
        t_launch = time.monotonic()
        dep.start()
        progress(f"started in {time.monotonic() - t_launch:.1f} s; waiting for every planner to drive")
        bus = Bus(BusConfig(mode="peer", connect=[dep.router_endpoint]), logs.get("bench_fleet"))
        try:
            for topic in (*(t for _, t, _ in STREAMS), keys.OBSTACLES):
                bus.subscribe_raw(f"{keys.ROOT}/*/{topic.service}/{topic.topic}", on_sample)
            deadline = time.monotonic() + START_WAIT_S
            while len(got.active) < n_vehicles and time.monotonic() < deadline and not dep.crashed():
                time.sleep(0.2)
            if len(got.active) < n_vehicles:
                raise LaunchError(f"only {len(got.active)} of {n_vehicles} planners drove within {START_WAIT_S:g} s"
                                  f" (crashed: {dep.crashed()})")
            time.sleep(settle_s)
            pids = {c.name: c.popen.pid for c in dep.children} | {"bench": os.getpid()}
            got.recording = True
            start_ns, t0 = time.time_ns(), time.monotonic()
            ticks0 = {name: _read_ticks(pid) for name, pid in pids.items()}
            waits0 = {name: _read_wait_ns(pid) for name, pid in pids.items()}
            time.sleep(duration_s)
            ticks1 = {name: _read_ticks(pid) for name, pid in pids.items()}
            waits1 = {name: _read_wait_ns(pid) for name, pid in pids.items()}
            end_ns, wall_s = time.time_ns(), time.monotonic() - t0
            got.recording = False
            load = os.getloadavg()
        finally:
            bus.close()
        crashed = dep.crashed()
    finally:
        dep.stop()
    clk = os.sysconf("SC_CLK_TCK")
    result["cpu_share"] = {name: round(cpu_share(ticks0[name], ticks1[name], wall_s, clk), 3)
                           for name in pids if ticks0[name] is not None and ticks1[name] is not None}
    result["cpu_share_total"] = round(sum(result["cpu_share"].values()), 3)
    result["runqueue_wait_share"] = {name: round(wait_share(waits0[name], waits1[name], wall_s), 3)
                                     for name in pids if waits0[name] is not None and waits1[name] is not None}
    result["cpu_share_per_vehicle"] = {name: round(share / n_vehicles, 4) for name, share in result["cpu_share"].items()
                                       if name not in ("router", "bench")}
    result["load_average"] = [round(x, 2) for x in load]
    result["crashed"] = crashed
    result["window_s"] = round(wall_s, 3)
    result["window_ns"] = [start_ns, end_ns]  # wall clock, as the services' log timestamps
    result["viz_hz"] = viz_hz
    left_out = [f"--without {s}" for s in SERVICES if s not in services]
    result["command"] = " ".join(["steerstack bench fleet", f"--vehicles {n_vehicles}", f"--duration {duration_s:g}",
                                  f"--obstacles {obstacles}", *left_out,
                                  *([f"--viz-hz {viz_hz:g}"] if viz_hz != FLEET_VIZ_HZ else [])])
    result["services_report"] = analyse(got.samples, vehicles, start_ns, end_ns, dep, services)
    result["perceived_obstacles"] = perceived(got.samples)
    return result


def perceived(samples: list[tuple[str, bytes]]) -> dict:
    """Obstacles per perception message (pedestrians and the neighbours' footprint disks in range)."""
    dec = msgspec.json.Decoder(_Perceived)
    topic = f"/{keys.OBSTACLES.service}/{keys.OBSTACLES.topic}"
    counts = [len(dec.decode(p).obstacles) for k, p in samples if k.endswith(topic)]
    return {"messages": len(counts), "mean": round(float(np.mean(counts)), 1) if counts else None,
            "max": max(counts, default=None)}


def analyse(samples: list[tuple[str, bytes]], vehicles: list[str], start_ns: int, end_ns: int, dep,
            services: tuple[str, ...]) -> dict:
    stamped, status_dec = msgspec.json.Decoder(_Stamped), msgspec.json.Decoder(_Status)
    stamps: dict[tuple[str, str], list[int]] = {}
    planner_cycle_ns: list[int] = []
    inactive = 0
    topic_of = {f"{t.service}/{t.topic}": svc for svc, t, _ in STREAMS}
    for key, payload in samples:
        parsed = keys.parse(key)
        if parsed is None:
            continue
        vehicle, rest = parsed[0], "/".join(parsed[1:])
        svc = topic_of.get(rest)
        if svc is None:
            continue
        if svc == "local_planner":
            st = status_dec.decode(payload)
            stamp = st.header.stamp_ns
            if start_ns <= stamp < end_ns:
                planner_cycle_ns.append(sum(st.stage_ns))
                inactive += not st.active
        else:
            stamp = stamped.decode(payload).header.stamp_ns
        stamps.setdefault((svc, vehicle), []).append(stamp)
    report: dict = {}
    for svc, _, period_s in STREAMS:
        period_ns = round(period_s * 1e9)
        per = {v: missed_cycles(stamps.get((svc, v), []), period_ns, start_ns, end_ns) for v in vehicles}
        gaps = [max_gap_ns(stamps.get((svc, v), []), start_ns, end_ns) for v in vehicles]
        report[svc] = {"rate_hz": round(1 / period_s, 3), "missed_cycles": sum(per.values()),
                       "missed_by_vehicle": {v: n for v, n in per.items() if n},
                       "slots": (end_ns - start_ns) // period_ns * len(vehicles),
                       "max_gap_ms": round(max(gaps) / 1e6, 3)}
    report["local_planner"]["cycle"] = percentiles_ms(planner_cycle_ns)
    report["local_planner"]["inactive_cycles"] = inactive
    threat_stamps = {v: stamps.get(("threat", v), []) for v in vehicles}
    report["threat"]["cycle_per_vehicle"] = percentiles_ms(within_tick_steps(threat_stamps, vehicles, 100_000_000))
    planner_stamps = {v: stamps.get(("local_planner", v), []) for v in vehicles}
    report["local_planner"]["stamp_step_per_vehicle"] = percentiles_ms(
        within_tick_steps(planner_stamps, vehicles, 100_000_000))
    for svc in services:
        try:
            log_path = dep.child(svc).log_path
        except KeyError:
            continue
        try:
            text = log_path.read_text(errors="replace")
        except OSError:
            continue
        loops = summarize_loops(loop_stats_in(text, start_ns, end_ns))
        if loops:
            report.setdefault(svc, {})["loops"] = loops
    return report


# -- the command --------------------------------------------------------------------------------


def render(r: dict) -> str:
    seen = r["perceived_obstacles"]
    lines = [f"fleet bench: {r['vehicles']} vehicles, {r['window_s']:.1f} s window, {r['obstacles']} pedestrians each "
             f"(obstacles per perception message: mean {seen['mean']}, max {seen['max']}), {r['cpus']} CPUs, "
             f"load {r['load_average']}"]
    rows = [("service", "missed", "max_gap_ms", "cycle p50/p99 ms", "loop tick p50/p99 ms", "loop missed", "cpu",
             "rq wait")]
    rep = r["services_report"]
    for svc in r["services"] + ["router", "bench"]:
        s = rep.get(svc, {})
        cyc = s.get("cycle") or s.get("cycle_per_vehicle")
        loops = s.get("loops", {})
        main = next((v for k, v in loops.items() if k != "config-loop"), None)
        rows.append((svc, str(s.get("missed_cycles", "-")), str(s.get("max_gap_ms", "-")),
                     f"{cyc['p50_ms']} / {cyc['p99_ms']}" if cyc and cyc["n"] else "-",
                     f"{main['tick_p50_ms']} / {main['tick_p99_ms']}" if main else "-",
                     str(main["missed"]) if main else "-", f"{r['cpu_share'].get(svc, 0.0):.2f}",
                     f"{r.get('runqueue_wait_share', {}).get(svc, 0.0):.2f}"))
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in rows]
    lines.append(f"cpu total: {r['cpu_share_total']:.2f} of {r['cpus']} cores; crashed: {r['crashed'] or 'none'}")
    target = rep["local_planner"]["missed_cycles"] == 0 and rep["threat"]["missed_cycles"] == 0
    lines.append(f"0 missed planner and threat cycles: {'yes' if target else 'NO'}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="steerstack bench fleet", description=__doc__.split("\n")[0])
    p.add_argument("--vehicles", type=int, default=20, help="vehicles every process serves (default 20)")
    p.add_argument("--duration", type=float, default=60.0, help="measured window, s (default 60)")
    p.add_argument("--obstacles", type=int, default=10,
                   help="pedestrians per vehicle walking along beside it (default 10; with its neighbours about 18 "
                        "obstacles in its perception)")
    p.add_argument("--without", action="append", default=[], choices=["recorder"],
                   help="leave the recorder out (every other service is needed to drive)")
    p.add_argument("--viz-hz", type=float, help="the recorder's Foxglove viz messages per vehicle and topic (default "
                                                 "fleet.toml's, 0: none; 10 is a single vehicle's default)")
    p.add_argument("--keep", type=Path, help="keep the run's files (logs, recording) in this directory")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = p.parse_args(argv)
    if not 1 <= args.vehicles <= 200:
        p.error(f"--vehicles {args.vehicles}: must be in [1, 200]")
    if not 1.0 <= args.duration <= 3600.0:
        p.error(f"--duration {args.duration}: must be in [1, 3600] s")
    if not 0 <= args.obstacles <= 500:
        p.error(f"--obstacles {args.obstacles}: must be in [0, 500]")
    if args.viz_hz is not None and not 0.0 <= args.viz_hz <= 100.0:
        p.error(f"--viz-hz {args.viz_hz}: must be in [0, 100]")
    services = tuple(s for s in SERVICES if s not in args.without)
    logs.configure("warning")
    say = (lambda m: print(m, file=sys.stderr)) if args.json else print
    from deploy.launcher import LaunchError

    try:
        if args.keep:
            args.keep.mkdir(parents=True, exist_ok=True)
            result = run(args.vehicles, args.duration, args.obstacles, args.keep, services, args.viz_hz, progress=say)
        else:
            with tempfile.TemporaryDirectory(prefix="fleet-bench-") as tmp:
                result = run(args.vehicles, args.duration, args.obstacles, Path(tmp), services, args.viz_hz,
                             progress=say)
    except LaunchError as exc:  # a service that did not start or never drove: named, with its log tail
        print(f"bench fleet: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(result) if args.json else render(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
