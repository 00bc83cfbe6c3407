"""Recorder shell: every sample on `fleet/**` -> queue -> one writer thread -> core.

The Zenoh callback only stamps the receive time and enqueues (it must stay
cheap: callbacks of one subscriber are serialized); the mcap Writer has no
locking, so exactly one thread touches the core. Liveliness changes of every
service are recorded too, on their `fleet/{vehicle}/alive/{service}` keys
(`AliveChange` JSON `{"alive": bool}`), so a recording shows when a peer died.
The Foxglove viz topics are derived in the writer thread too (core ->
viz.Visualizer), never in the callback.

The recorder needs no other service's code: what a service runs with is on
the wire (the local planner's configuration on `local_planner/config`) and is
recorded like any other key.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import queue
import shlex
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path
from typing import Annotated

import msgspec
import zenoh
from msgspec import Meta

from common import keys, logs
from common.bus import Bus
from common.clock import now_ns
from common.config import ConfigError
from common.scenario import Scenario, load_scenario
from services.recorder.channel_schema import AliveChange
from services.recorder.core import Recorder, RecorderParams, RecordingInfo
from services.recorder.viz import DEFAULT_FOOTPRINT, FootprintBox, Visualizer

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_DIR = Path("recordings")
_IDLE_FLUSH_S = 0.2
_STOP = object()


def default_out(start_ns: int) -> Path:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(start_ns / 1e9))
    return DEFAULT_DIR / f"{stamp}.mcap"


def software_version() -> str:
    """steerstack's package version: the installed distribution's, else the source tree's pyproject."""
    try:
        return importlib.metadata.version("steerstack")
    except importlib.metadata.PackageNotFoundError:
        pass
    pyproject = REPO_ROOT / "pyproject.toml"
    if pyproject.exists():
        return tomllib.loads(pyproject.read_text())["project"]["version"]
    return "unknown"


def git_describe() -> str:
    """`git describe --always --dirty` of the source tree; "" when git or the checkout is missing."""
    try:
        done = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"], cwd=REPO_ROOT, capture_output=True, text=True,
            timeout=2,
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


def run_parameters(sc: Scenario) -> dict[str, str]:
    """What the scenario itself fixes, as JSON text (MCAP metadata values are strings): the vehicle profile
    and the mission context; a fleet scenario's per vehicle, `vehicle_profiles` and `mission_contexts`, JSON
    objects by vehicle id. A service's own configuration is on the wire, recorded with the traffic."""
    if not sc.fleet:
        return {"vehicle_profile": msgspec.json.encode(sc.vehicle_profile()).decode(),
                "mission_context": sc.mission.context}
    views = {v: sc.for_vehicle(v) for v in sc.vehicle_ids()}
    return {"vehicle_profiles": msgspec.json.encode({v: view.vehicle_profile() for v, view in views.items()}).decode(),
            "mission_contexts": msgspec.json.encode({v: view.mission.context for v, view in views.items()}).decode()}


def footprints(sc: Scenario) -> tuple[FootprintBox, dict[str, FootprintBox]]:
    """The viz footprint until a vehicle's PlannerConfig names its own: the scenario's profile, or with a fleet
    each vehicle's (and the first one's for a vehicle the fleet does not name)."""
    if not sc.fleet:
        return FootprintBox.of(sc.vehicle_profile()), {}
    by_vehicle = {v: FootprintBox.of(sc.for_vehicle(v).vehicle_profile()) for v in sc.vehicle_ids()}
    return next(iter(by_vehicle.values())), by_vehicle


class RecorderService:
    def __init__(self, bus: Bus, recorder: Recorder) -> None:
        self.bus = bus
        self.recorder = recorder
        self.log = logs.get("recorder", path=str(recorder.path))
        self._queue: queue.Queue = queue.Queue()  # unbounded: the recorder must not drop
        self._thread = threading.Thread(target=self._drain, name="recorder-writer", daemon=True)
        self._subs: list = []

    def start(self) -> None:
        self._thread.start()
        self._subs.append(self.bus.subscribe_raw(keys.ALL, self._on_sample))
        self._subs.append(self.bus.watch_alive(keys.alive_any(), self._on_alive))
        self.log.info("recording")

    def stop(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._subs.clear()
        self._queue.put(_STOP)
        self._thread.join(timeout=30.0)
        if self._thread.is_alive():
            self.log.error("writer_stuck", queued=self._queue.qsize())
            return
        counts = self.recorder.finish()
        self.log.info("finished", messages=sum(counts.values()), keys=len(counts),
                      viz_messages=sum(self.recorder.viz_counts.values()), files=[str(p) for p in self.recorder.paths])

    def _on_sample(self, sample) -> None:
        received_ns = now_ns()
        if sample.kind != zenoh.SampleKind.PUT:
            return
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes(), received_ns))

    def _on_alive(self, key: str, alive: bool) -> None:
        self._queue.put((key, msgspec.json.encode(AliveChange(alive=alive)), now_ns()))

    def _drain(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=_IDLE_FLUSH_S)
            except queue.Empty:
                self.recorder.flush()
                continue
            if item is _STOP:
                return
            key, payload, received_ns = item
            files = len(self.recorder.paths)
            try:
                self.recorder.write(key, payload, received_ns)
            except Exception:  # one bad sample must not end the recording
                self.log.exception("write_failed", key=key)
            if len(self.recorder.paths) != files:
                self.log.info("rotated", file=str(self.recorder.paths[-1]))
            if self._queue.empty():
                self.recorder.flush()


class RecorderServiceParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The recorder service's `--params FILE.toml` (docs/configuration.md), in the units people think in."""

    chunk_kib: Annotated[int, Meta(ge=4, le=65536)] = 256  # zstd chunk: bounds what a SIGKILL loses
    rotate_mib: Annotated[float, Meta(ge=0.0)] = 0.0  # next file (<stem>-001.mcap, ...) at this size; 0: never
    rotate_s: Annotated[float, Meta(ge=0.0)] = 0.0  # next file once a file spans this much log time; 0: never
    viz_rate_hz: Annotated[float, Meta(ge=0.0, le=100.0)] = 10.0  # Foxglove viz per vehicle and topic; 0: none

    def recorder(self) -> RecorderParams:
        return RecorderParams(chunk_size_bytes=self.chunk_kib * 1024, rotate_bytes=round(self.rotate_mib * 2**20),
                              rotate_ns=round(self.rotate_s * 1e9))


def build(bus: Bus, args: argparse.Namespace, params: RecorderServiceParams) -> RecorderService:
    start_ns = now_ns()
    out = args.out or default_out(start_ns)
    if out.exists():
        raise ConfigError(f"--out {out}: file exists; the recorder never overwrites a run")
    sc = load_scenario(args.scenario) if args.scenario else None  # a bad scenario fails at start
    info = RecordingInfo(
        start_time_ns=start_ns,
        software_version=software_version(),
        command_line=shlex.join(sys.argv),
        scenario=str(args.scenario or ""),
        descriptor=str(args.descriptor or ""),
        recording_path=str(out),
        scenario_path=sc.source if sc is not None else "",
        git_describe=git_describe(),
    )
    viz_hz = params.viz_rate_hz if args.viz_hz is None else args.viz_hz
    if not 0.0 <= viz_hz <= 100.0:
        raise ConfigError(f"--viz-hz {viz_hz!r}: must be in [0, 100] Hz (0: no viz topics)")
    visualizer = None
    if viz_hz:
        default, by_vehicle = footprints(sc) if sc is not None else (DEFAULT_FOOTPRINT, {})
        visualizer = Visualizer(default, max_rate_hz=viz_hz, footprints=by_vehicle)
    parameters = run_parameters(sc) if sc is not None else {}
    return RecorderService(bus, Recorder(out, info, params.recorder(), parameters=parameters, visualizer=visualizer))
