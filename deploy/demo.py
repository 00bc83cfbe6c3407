"""`steerstack demo`: one scenario mission, end to end, then a summary.

Launches the default descriptor on the scenario, asks the mission manager to
start the scenario's mission, shows mission state and distance covered while
it runs, and ends when the mission is COMPLETED or FAILED, at the scenario's
time limit, or on Ctrl-C. The summary (`summarize`, a pure function of the
samples received) gives the outcome, time, path deviation, clearance,
collisions, completion score and e-brake events, then the MCAP path and the
PNG of the run (`deploy.plot.plot_recording`).
"""

from __future__ import annotations

import argparse
import importlib.util
import signal
import threading
import time
from pathlib import Path
from typing import NamedTuple, Sequence

import msgspec
import numpy as np

from common import keys, logs
from common.bus import RequestError
from common.config import ConfigError
from common.path_deviation import distance_to_polyline, rms_and_max
from common.scenario import Scenario
from common.schemas import (
    EmergencyBrake,
    GlobalPath,
    GroundTruth,
    MissionReply,
    MissionState,
    PlannerStatus,
)
from deploy.descriptor import load_descriptor, override
from deploy.launcher import Deployment, LaunchError, progress_printer
from services.mission_manager.node import scenario_mission
from services.threat import registry as threat_registry

TERMINAL_STATES = {"COMPLETED": "completed", "FAILED": "failed"}
MISSION_REQUEST_TIMEOUT_S = 10.0


class RunSummary(msgspec.Struct, frozen=True):
    outcome: str  # completed | failed | timeout | crashed | start_failed | rejected | interrupted
    time_s: float
    distance_m: float
    rms_deviation_m: float | None  # None: no path, or no motion while one was known
    max_deviation_m: float | None
    min_clearance_m: float | None
    collisions: int  # rising edges of GroundTruth.collision
    completion_score: float | None  # the last PlannerStatus.completion.score
    ebrake_events: int  # rising edges of EmergencyBrake.active
    reason: str = ""
    crashed: list[str] = []

    @property
    def ok(self) -> bool:
        return self.outcome == "completed" and self.collisions == 0 and not self.crashed


def rising_edges(flags: Sequence[bool]) -> int:
    edges, prev = 0, False
    for f in flags:
        edges += f and not prev
        prev = f
    return edges


def summarize(
    outcome: str,
    time_s: float,
    ground_truth: Sequence[GroundTruth],
    paths: Sequence[GlobalPath],
    ebrakes: Sequence[EmergencyBrake],
    completion_score: float | None,
    reason: str = "",
    crashed: Sequence[str] = (),
) -> RunSummary:
    """The run's figures from the samples the demo received.

    Each ground-truth sample is measured against the newest path published
    at or before it (replans replace the path); samples before the first
    path (the vehicle waiting for its route) are not measured. The samples
    passed the bus's decode (docs/wire-rules.md), so each path's arrays agree.
    """
    gt = sorted(ground_truth, key=lambda g: g.header.stamp_ns)
    by_time = sorted(paths, key=lambda p: p.header.stamp_ns)
    deviations = []
    for k, path in enumerate(by_time):
        since = path.header.stamp_ns
        until = by_time[k + 1].header.stamp_ns if k + 1 < len(by_time) else None
        pts = [g for g in gt if g.header.stamp_ns >= since and (until is None or g.header.stamp_ns < until)]
        if pts and path.x:
            deviations.append(distance_to_polyline([g.x for g in pts], [g.y for g in pts], path.x, path.y))
    rms_m, max_m = rms_and_max(np.concatenate(deviations) if deviations else np.empty(0))
    return RunSummary(
        outcome=outcome,
        time_s=time_s,
        distance_m=gt[-1].distance_travelled_m if gt else 0.0,
        rms_deviation_m=rms_m,
        max_deviation_m=max_m,
        min_clearance_m=min(g.min_clearance_m for g in gt) if gt else None,
        collisions=rising_edges([g.collision for g in gt]),
        completion_score=completion_score,
        ebrake_events=rising_edges([e.active for e in sorted(ebrakes, key=lambda e: e.header.stamp_ns)]),
        reason=reason,
        crashed=list(crashed),
    )


class Samples:
    """What the demo hears about one vehicle, appended from subscriber threads."""

    def __init__(self) -> None:
        self.ground_truth: list[GroundTruth] = []
        self.paths: dict[tuple[str, int], GlobalPath] = {}  # the 1 Hz re-publication adds nothing
        self.ebrakes: list[EmergencyBrake] = []
        self.state: MissionState | None = None
        self.completion_score: float | None = None
        self._lock = threading.Lock()

    def subscribe(self, bus, vehicle: str) -> None:
        bus.subscribe(keys.GROUND_TRUTH.for_vehicle(vehicle), GroundTruth, self._locked(self.ground_truth.append))
        bus.subscribe(keys.PATH.for_vehicle(vehicle), GlobalPath, self._locked(self._on_path))
        bus.subscribe(keys.EBRAKE.for_vehicle(vehicle), EmergencyBrake, self._locked(self.ebrakes.append))
        bus.subscribe(keys.MISSION_STATE.for_vehicle(vehicle), MissionState, self._locked(self._on_state))
        # The whole PlannerStatus, not a view of it: a partial type would skip its invariants.
        bus.subscribe(keys.PLANNER_STATUS.for_vehicle(vehicle), PlannerStatus, self._locked(self._on_status))

    def _locked(self, fn):
        def call(msg) -> None:
            with self._lock:
                fn(msg)

        return call

    def _on_path(self, msg: GlobalPath) -> None:
        self.paths.setdefault((msg.route_id, msg.revision), msg)

    def _on_state(self, msg: MissionState) -> None:
        self.state = msg

    def _on_status(self, msg: PlannerStatus) -> None:
        if msg.completion is not None:
            self.completion_score = msg.completion.score

    def snapshot(self) -> tuple[list[GroundTruth], list[GlobalPath], list[EmergencyBrake], float | None]:
        with self._lock:
            return list(self.ground_truth), list(self.paths.values()), list(self.ebrakes), self.completion_score

    def distance_m(self) -> float:
        with self._lock:
            return self.ground_truth[-1].distance_travelled_m if self.ground_truth else 0.0


def make_picture(mcap: Path, png: Path, scenario: str) -> str:
    """Draw the run; returns what to print in the summary (the PNG path or why there is none)."""
    if importlib.util.find_spec("deploy.plot") is None:
        return "not drawn: deploy.plot is missing"
    if not mcap.exists():
        return f"not drawn: no recording at {mcap}"
    from deploy.plot import plot_recording

    try:
        return str(plot_recording(mcap, png, scenario=scenario))
    except Exception as exc:  # the summary must still appear
        return f"not drawn: {type(exc).__name__}: {exc}"


def summary_table(s: RunSummary, scenario: str, mcap: Path, picture: str, logs_dir: Path):
    from rich.table import Table

    def metres(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f} m"

    colour = "green" if s.ok else "red"
    t = Table(title=f"steerstack demo: {scenario}", show_header=False)
    t.add_column("", style="bold")
    t.add_column("", overflow="fold")  # file paths wrap rather than lose their tail
    rows = [
        ("outcome", f"[{colour}]{s.outcome}[/{colour}]" + (f" ({s.reason})" if s.reason else "")),
        ("time", f"{s.time_s:.1f} s"),
        ("distance covered", metres(s.distance_m)),
        ("path deviation RMS / max", f"{metres(s.rms_deviation_m)} / {metres(s.max_deviation_m)}"),
        ("minimum clearance", metres(s.min_clearance_m)),
        ("collisions", f"[{'red' if s.collisions else 'green'}]{s.collisions}[/]"),
        ("completion score", "-" if s.completion_score is None else f"{s.completion_score:.2f}"),
        ("e-brake events", str(s.ebrake_events)),
        ("crashed processes", ", ".join(s.crashed) or "none"),
        ("recording", str(mcap)),
        ("picture", picture),
        ("logs", str(logs_dir)),
    ]
    for row in rows:
        t.add_row(*row)
    return t


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


class DemoRun(NamedTuple):
    """One finished demo run: its summary and where its files are."""

    summary: RunSummary
    scenario: str  # the scenario's name
    vehicle: str  # the vehicle the summary is about (the descriptor's first)
    mcap: Path
    picture: str  # the PNG path, or why there is none
    log_dir: Path
    failure_report: list[str]  # what the launcher says about crashed processes


def run_demo(scenario: str, timeout_s: float | None = None, descriptor: str = "default",
             recordings: Path = Path("recordings"), view: bool = False, console=None,
             threat: str | None = None) -> DemoRun:
    """Launch, run the scenario's mission to its end, stop, summarize and draw (raises ConfigError on a bad
    descriptor or scenario). Ctrl-C / SIGTERM end the run with outcome `interrupted`; the signal handlers
    are restored before it returns."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    console = console or Console(stderr=True)
    desc = override(load_descriptor(descriptor), scenario=scenario, threat=threat)
    dep = Deployment(desc, recordings_dir=recordings, on_progress=progress_printer(console))
    sc = dep.scenario
    vehicle = desc.vehicles[0]
    limit_s = timeout_s or sc.time_limit_s
    samples = Samples()
    outcome, reason, t_start = "interrupted", "", time.monotonic()
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # even when it came in ignored (deploy/launcher.py)
    signal.signal(signal.SIGTERM, _interrupt)
    viewer = None
    try:
        with console.status(f"launching {len(dep.processes)} processes for {sc.name}"):
            dep.start()
        if view:
            from deploy.view import start_for_demo

            viewer = start_for_demo(dep.router_endpoint, console.print)
        samples.subscribe(dep.bus, vehicle)
        reply = dep.bus.request(
            keys.MISSION_COMMAND.for_vehicle(vehicle),
            scenario_mission(sc, dep.run),
            MissionReply,
            timeout_s=MISSION_REQUEST_TIMEOUT_S,
        )
        if not reply.ok:
            outcome, reason = "rejected", reply.reason
        else:
            t_start = time.monotonic()
            columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[dist]}"))
            with Progress(*columns, TimeElapsedColumn(), console=console) as bar:
                task = bar.add_task(sc.name, total=None, dist="")

                def finished() -> bool:
                    st = samples.state
                    label = "starting" if st is None else f"{st.state} {st.substate}".strip()
                    dist = samples.distance_m()
                    # The bar is the mission's progress (each task an equal share), the text the distance and
                    # the task: a route's length says little about a mission of several tasks.
                    where = f", task {st.task_index + 1}/{st.task_count}" if st is not None and st.task_count > 1 \
                        and st.task_index >= 0 else ""
                    bar.update(task, description=f"{sc.name}: {label}", total=1.0,
                               completed=st.progress if st is not None else 0.0, dist=f"{dist:.1f} m{where}")
                    return st is not None and st.state in TERMINAL_STATES

                ended = dep.wait(until=finished, timeout_s=limit_s, poll_s=0.2)
            st = samples.state
            if ended == "condition":
                outcome, reason = TERMINAL_STATES[st.state], st.reason
            elif ended == "timeout":
                last = st.state if st else "unknown"
                outcome, reason = "timeout", f"no COMPLETED within {limit_s:g} s (state {last})"
            else:
                outcome, reason = "crashed", ", ".join(dep.crashed())
    except KeyboardInterrupt:
        pass
    except (LaunchError, RequestError) as exc:
        outcome = "start_failed" if isinstance(exc, LaunchError) else "rejected"
        reason = str(exc).splitlines()[0]
        console.print(f"[red]{exc}[/red]", highlight=False)
    finally:
        elapsed = time.monotonic() - t_start
        snapshot = samples.snapshot()
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        with console.status("stopping"):
            if viewer is not None:
                viewer.stop()  # its session links through the router: closed before the router goes
            dep.stop()
        signal.signal(signal.SIGINT, handlers[0])
        signal.signal(signal.SIGTERM, handlers[1])
    summary = summarize(outcome, elapsed, *snapshot, reason=reason, crashed=dep.crashed())
    picture = make_picture(dep.mcap_path, dep.mcap_path.with_suffix(".png"), sc.source)
    return DemoRun(summary, sc.name, vehicle, dep.mcap_path, picture, dep.log_dir, dep.failure_report())


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console

    p = argparse.ArgumentParser(prog="steerstack demo", description="run one scenario mission end to end")
    p.add_argument("--scenario", default="warehouse_aisle", help="scenario name or path")
    p.add_argument("--timeout", type=float, help="seconds for the mission (default: the scenario's time_limit_s)")
    p.add_argument("--descriptor", default="default", help="deployment descriptor (name or path)")
    p.add_argument("--recordings", type=Path, default=Path("recordings"), help="where runs land")
    p.add_argument("--view", action="store_true", help="serve the run live to Foxglove (steerstack view, port 8765)")
    p.add_argument("--threat", help="the threat implementation (default: the descriptor's; docs/threat-models.md)")
    args = p.parse_args(argv)
    console = Console(stderr=True)
    logs.configure("warning")
    try:
        if args.threat is not None:
            threat_registry.get(args.threat)  # an unknown name fails here, listing the known ones
        run = run_demo(args.scenario, args.timeout, args.descriptor, args.recordings, args.view, console,
                       threat=args.threat)
    except ConfigError as exc:
        console.print(f"[red]demo: {exc}[/red]")
        return 2
    console.print(summary_table(run.summary, run.scenario, run.mcap, run.picture, run.log_dir))
    for paragraph in run.failure_report:
        console.print(f"[red]{paragraph}[/red]", highlight=False)
    return 0 if run.summary.ok else 1
