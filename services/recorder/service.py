"""Recorder shell: every sample on `fleet/**` -> queue -> one writer thread -> core.

The Zenoh callback only stamps the receive time and enqueues (it must stay
cheap: callbacks of one subscriber are serialized); the mcap Writer has no
locking, so exactly one thread touches the core. Liveliness changes of every
service are recorded too, on their `fleet/{vehicle}/alive/{service}` keys
(schemaless JSON `{"alive": bool}`), so a recording shows when a peer died.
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

import msgspec
import zenoh

from common import keys, logs
from common.bus import Bus
from common.clock import now_ns
from common.config import ConfigError
from services.recorder.core import Recorder, RecorderParams, RecordingInfo

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_DIR = Path("recordings")
_IDLE_FLUSH_S = 0.2
_STOP = object()


class _AliveChange(msgspec.Struct, frozen=True):
    alive: bool


def default_out(start_ns: int) -> Path:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(start_ns / 1e9))
    return DEFAULT_DIR / f"{stamp}.mcap"


def software_version() -> str:
    """Installed distribution version, else the source tree's version and commit."""
    try:
        return importlib.metadata.version("steerstack")
    except importlib.metadata.PackageNotFoundError:
        pass
    version = "unknown"
    pyproject = REPO_ROOT / "pyproject.toml"
    if pyproject.exists():
        version = tomllib.loads(pyproject.read_text())["project"]["version"]
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=2
        ).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        commit = ""
    return f"{version}+{commit}" if commit else version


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
        self.log.info("finished", messages=sum(counts.values()), keys=len(counts))

    def _on_sample(self, sample) -> None:
        received_ns = now_ns()
        if sample.kind != zenoh.SampleKind.PUT:
            return
        self._queue.put((str(sample.key_expr), sample.payload.to_bytes(), received_ns))

    def _on_alive(self, key: str, alive: bool) -> None:
        self._queue.put((key, msgspec.json.encode(_AliveChange(alive=alive)), now_ns()))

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
            try:
                self.recorder.write(key, payload, received_ns)
            except Exception:  # one bad sample must not end the recording
                self.log.exception("write_failed", key=key)
            if self._queue.empty():
                self.recorder.flush()


def build(bus: Bus, args: argparse.Namespace) -> RecorderService:
    start_ns = now_ns()
    out = args.out or default_out(start_ns)
    if out.exists():
        raise ConfigError(f"--out {out}: file exists; the recorder never overwrites a run")
    info = RecordingInfo(
        start_time_ns=start_ns,
        software_version=software_version(),
        command_line=shlex.join(sys.argv),
        scenario=str(args.scenario or ""),
        descriptor=str(args.descriptor or ""),
    )
    try:
        params = msgspec.convert({"chunk_size_bytes": args.chunk_kib * 1024}, RecorderParams)
    except msgspec.ValidationError as exc:
        raise ConfigError(f"--chunk-kib: {exc}") from None
    return RecorderService(bus, Recorder(out, info, params))
