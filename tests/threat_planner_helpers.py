"""Builders for the threat and global-planner contract tests: a tiny scenario, a test
session on a free loopback port, the real service process, an inbox to wait on."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from common import keys, logs
from common.bus import Bus, BusConfig

REPO = Path(__file__).resolve().parents[1]
WAIT_S = 15.0

SCENARIO_TOML = """\
name = "contract_yard"
vehicle = "golf_cart"
sdf_resolution_m = 0.2
sdf_size_cells = 100
inflation_m = 0.5

[world]
bounds = [-20.0, -20.0, 40.0, 20.0]

[[world.polygons]]
points = [[10.0, 3.0], [12.0, 3.0], [12.0, 5.0], [10.0, 5.0]]

[[world.circles]]
x = 20.0
y = -4.0
radius_m = 1.0

[start]
x = 0.0
y = 0.0
psi = 0.0

[mission]
waypoints = [[15.0, 0.0], [15.0, 10.0]]
"""


def write_scenario(directory: Path) -> Path:
    path = directory / "contract_yard.toml"
    path.write_text(SCENARIO_TOML)
    return path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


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


def wait_alive(bus: Bus, proc: subprocess.Popen, log_path: Path, vehicle: str, service: str) -> None:
    deadline = time.monotonic() + WAIT_S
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
