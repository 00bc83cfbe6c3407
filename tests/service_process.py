"""Harness for contract tests: a test session on a free loopback port, the real
service process started with subprocess (never fork), an inbox to wait on."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh

from common import keys, logs
from common.bus import Bus, BusConfig
from deploy.launcher import free_port as launcher_free_port

REPO = Path(__file__).resolve().parents[1]
WAIT_S = 15.0


def free_port() -> int:
    return launcher_free_port("127.0.0.1")


def listening_bus(port: int) -> Bus:
    """The test's session, listening on 127.0.0.1:port for the service to connect."""
    return Bus(BusConfig(listen=[f"tcp/127.0.0.1:{port}"]), logs.get("contract_test"))


class Inbox:
    """Messages received on one key, with a wait for the first one matching a predicate."""

    def __init__(self) -> None:
        self.items: list = []
        self._cv = threading.Condition()

    def add(self, msg) -> None:
        with self._cv:
            self.items.append(msg)
            self._cv.notify_all()

    def mark(self) -> int:
        with self._cv:
            return len(self.items)

    def wait_for(self, predicate=lambda m: True, since: int = 0, timeout_s: float = WAIT_S):
        deadline = time.monotonic() + timeout_s
        with self._cv:
            while True:
                for msg in self.items[since:]:
                    if predicate(msg):
                        return msg
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no matching message within {timeout_s} s; last: {self.items[-3:]}")
                self._cv.wait(left)


def start_service(module: str, vehicle: str, port: int, log_path: Path, *extra: str) -> subprocess.Popen:
    with open(log_path, "wb") as log_file:
        return subprocess.Popen(
            [sys.executable, "-m", module, "--vehicle", vehicle, "--connect", f"tcp/127.0.0.1:{port}", *extra],
            cwd=REPO,
            stdout=subprocess.DEVNULL,
            stderr=log_file,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )


def wait_alive(bus: Bus, proc: subprocess.Popen, log_path: Path, vehicle: str, service: str,
               timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not bus.alive_now(keys.alive(vehicle, service), timeout_s=0.5):
        assert proc.poll() is None, f"{service} exited: {log_path.read_text()}"
        assert time.monotonic() < deadline, f"{service} never declared its liveliness token"


def stop_service(proc: subprocess.Popen, log_path: Path) -> None:
    """SIGINT, then wait; a clean stop exits 0."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, log_path.read_text()


def log_records(log_path: Path) -> list[dict]:
    """The JSON log lines a service wrote so far (other lines skipped)."""
    records = []
    for line in log_path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except ValueError:
            pass
    return records


def send_raw(bus: Bus, key: str, payloads) -> None:
    """Put payloads on `key` as they are, bypassing the Struct (and so its invariants).

    Blocking congestion control: a burst on a loaded machine must not lose a case to a full queue
    (the default drops), or the test would blame the service for a message it never got.
    """
    for payload in payloads:
        bus.session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def wait_dropped(log_path: Path, key: str, cases, proc: subprocess.Popen | None = None,
                 timeout_s: float = WAIT_S) -> None:
    """Wait for one `message_dropped` line on `key` per bad case (tests/bad_messages.py), its words in the error."""
    deadline = time.monotonic() + timeout_s
    while True:
        errors = [r.get("error", "") for r in log_records(log_path)
                  if r.get("event") == "message_dropped" and r.get("key") == key]
        missing = [c.name for c in cases if not any(c.words in e for e in errors)]
        if not missing:
            return
        assert proc is None or proc.poll() is None, f"the service exited: {log_path.read_text()[-2000:]}"
        assert time.monotonic() < deadline, f"no message_dropped on {key} for {missing}; logged: {errors[-5:]}"
        time.sleep(0.05)
