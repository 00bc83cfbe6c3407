"""A secured site on loopback for the security tests: a CA, identities, their Zenoh configs, a router.

The router is the real one (`python -m deploy.router --zenoh-config ...`) in a subprocess,
listening on a free 127.0.0.1 port with mTLS and the access control from deploy/certs.py.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh

from deploy import certs
from deploy.launcher import free_port, tcp_reachable, log_tail

REPO = Path(__file__).resolve().parents[2]
START_TIMEOUT_S = 15.0
STOP_TIMEOUT_S = 10.0
WAIT_S = 10.0

IDENTITIES = {"amr1": "vehicle", "amr2": "vehicle", "edge1": "edge", "operator1": "operator", "router": "router"}


class Site:
    def __init__(self, directory: Path) -> None:
        self.dir = directory / "certs"
        self.port = free_port("127.0.0.1")
        self.endpoint = f"tls/127.0.0.1:{self.port}"
        certs.init_ca(self.dir)
        for name, role in IDENTITIES.items():
            certs.issue(self.dir, name, role)
        self.configs: dict[str, Path] = {}
        for name, role in IDENTITIES.items():
            conf = (certs.zenoh_config(self.dir, name, role, listen=[self.endpoint]) if role == "router"
                    else certs.zenoh_config(self.dir, name, role, connect=[self.endpoint]))
            self.configs[name] = certs.write_zenoh_config(self.dir / f"{name}.json5", conf, "security test")
        self.log_path = directory / "router.log"
        self.router: subprocess.Popen | None = None
        self._sessions: list[zenoh.Session] = []

    def start_router(self, *extra: str) -> None:
        env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
        with open(self.log_path, "ab") as log:
            self.router = subprocess.Popen(
                [sys.executable, "-m", "deploy.router", "--zenoh-config", str(self.configs["router"]),
                 "--log-level", "warning", *extra],
                cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + START_TIMEOUT_S
        while not tcp_reachable("127.0.0.1", self.port):
            if self.router.poll() is not None or time.monotonic() > deadline:
                raise AssertionError(f"router did not start (code {self.router.poll()}):\n{log_tail(self.log_path)}")
            time.sleep(0.05)

    def session(self, name: str) -> zenoh.Session:
        """A session with NAME's identity (its own config file), closed with the site."""
        s = zenoh.open(zenoh.Config.from_file(str(self.configs[name])))
        self._sessions.append(s)
        return s

    def close(self) -> None:
        for s in self._sessions:
            if not s.is_closed():
                s.close()
        if self.router is not None and self.router.poll() is None:
            self.router.send_signal(signal.SIGINT)
            try:
                self.router.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.router.kill()
                self.router.wait()


class Received:
    """Every sample a subscriber got: (key, payload), with a wait for one of them."""

    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self._cv = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:
        with self._cv:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes()))
            self._cv.notify_all()

    def wait_for(self, item: tuple[str, bytes], timeout_s: float = WAIT_S) -> None:
        with self._cv:
            if not self._cv.wait_for(lambda: item in self.items, timeout_s):
                raise AssertionError(f"{item} not received within {timeout_s} s; got {self.items}")

    def payloads(self) -> list[bytes]:
        with self._cv:
            return [p for _, p in self.items]


def subscribe(session: zenoh.Session, key: str) -> Received:
    got = Received()
    session.declare_subscriber(key, got)
    return got


def wait_subscribed(session: zenoh.Session, key: str, got: Received, probe: bytes = b"probe") -> zenoh.Publisher:
    """A publisher on `key`, as the services declare theirs, once a probe it sent has reached `got`.

    A declared publisher sends only after the router told it of a matching subscriber, so this
    also checks that the access control lets those declarations through.
    """
    pub = session.declare_publisher(key)
    deadline = time.monotonic() + WAIT_S
    while (key, probe) not in got.items:
        if time.monotonic() > deadline:
            raise AssertionError(f"nothing published on {key} reached the subscriber within {WAIT_S} s")
        pub.put(probe)
        time.sleep(0.05)
    return pub
