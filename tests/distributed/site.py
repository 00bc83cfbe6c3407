"""A vehicle and an edge host in network namespaces, the link proxy between them (deploy/netns.py).

`NetnsSite` starts, from the shipped `deploy/descriptors/site.toml` with namespace addresses:

- the link proxy in the link namespace (10.77.1.2:7447 -> 10.77.2.1:7447), its control on a Unix socket;
- the edge host in the edge namespace: its router on 0.0.0.0:7447, the edge processes;
- the vehicle host in the vehicle namespace: its router on loopback, linked to the edge through the proxy.

Each host is a host agent (tests/distributed/host_agent.py); `call(host, op)` sends it a command.
Everything is stopped and the namespaces removed by `close()` (the fixture does it).
"""

from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from deploy.descriptor import DESCRIPTOR_DIR
from deploy.link_proxy import ProxyControl
from deploy.netns import EDGE_ADDR, LINK_VEHICLE_ADDR, SiteNamespaces

REPO = Path(__file__).resolve().parents[2]
ROUTER_PORT = 7447
START_TIMEOUT_S = 240.0  # a fresh clone compiles the numba kernels at the first start
REPLY_TIMEOUT_S = 60.0


def netns_site_descriptor(dest: Path) -> Path:
    """site.toml with the namespace addresses: the edge listens on its interfaces, the vehicle reaches it
    through the proxy."""
    text = (DESCRIPTOR_DIR / "site.toml").read_text()
    edge = 'name = "edge"\nrole = "edge"\nrouter = "tcp/127.0.0.1:7447"\n'
    assert edge in text, "site.toml's edge host changed: update tests/distributed/site.py"
    text = text.replace(edge, 'name = "edge"\nrole = "edge"\n'
                              f'router = "tcp/0.0.0.0:{ROUTER_PORT}"\n'
                              f'address = "tcp/{LINK_VEHICLE_ADDR}:{ROUTER_PORT}"\n')
    dest.write_text(text)
    return dest


class HostAgent:
    def __init__(self, argv: list[str], log: Path) -> None:
        env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
        self.log = log
        self._log_file = open(log, "ab")
        self.proc = subprocess.Popen(argv, cwd=REPO, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self._log_file, text=True)

    def call(self, op: str, timeout_s: float = REPLY_TIMEOUT_S, **fields) -> dict:
        self.proc.stdin.write(json.dumps({"op": op, **fields}) + "\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout_s)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            tail = self.log.read_text(errors="replace")[-3000:]
            raise RuntimeError(f"host agent gave no answer to {op!r} (exit {self.proc.poll()}); its log:\n{tail}")
        reply = json.loads(line)
        if not reply.pop("ok"):
            raise RuntimeError(f"host agent {op!r}: {reply['error']}")
        return reply

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.call("stop", timeout_s=60.0)
            except (RuntimeError, OSError, ValueError):
                pass
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for f in (self.proc.stdin, self.proc.stdout, self._log_file):
            f.close()


class NetnsSite:
    def __init__(self, tmp_path: Path) -> None:
        self.tmp = tmp_path
        self.ns = SiteNamespaces()
        self.agents: dict[str, HostAgent] = {}
        self.proxy_proc: subprocess.Popen | None = None
        self.proxy = ProxyControl(tmp_path / "proxy.sock")
        self.descriptor = netns_site_descriptor(tmp_path / "site.toml")
        self.run = f"netns-{self.ns.tag}"
        self.stopped: dict[str, dict] = {}

    def start(self) -> "NetnsSite":
        self.ns.create()
        env = dict(os.environ, PYTHONPATH=str(REPO))
        self._proxy_log = open(self.tmp / "proxy.log", "ab")
        self.proxy_proc = subprocess.Popen(
            [*self.ns.exec_prefix(self.ns.link), sys.executable, "-m", "deploy.link_proxy",
             "--listen", f"{LINK_VEHICLE_ADDR}:{ROUTER_PORT}", "--target", f"{EDGE_ADDR}:{ROUTER_PORT}",
             "--control", str(self.proxy.path)],
            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=self._proxy_log, text=True)
        ready, _, _ = select.select([self.proxy_proc.stdout], [], [], 30)
        assert ready and self.proxy_proc.stdout.readline(), "the link proxy did not start"
        for host, ns in (("edge", self.ns.edge), ("vehicle:amr1", self.ns.vehicle)):
            name = host.split(":")[0]
            argv = [*self.ns.exec_prefix(ns), sys.executable, "-m", "tests.distributed.host_agent",
                    str(self.descriptor), "--host", host, "--recordings", str(self.tmp / name), "--run", self.run]
            self.agents[name] = HostAgent(argv, self.tmp / f"agent-{name}.log")
            self.agents[name].call("start", timeout_s=START_TIMEOUT_S)
        return self

    def call(self, host: str, op: str, **fields) -> dict:
        return self.agents[host].call(op, **fields)

    def poll(self, host: str) -> dict:
        return self.call(host, "poll")

    def wait_for(self, host: str, pred: Callable[[dict], bool], timeout_s: float, poll_s: float = 0.2) -> dict | None:
        """Poll `host` until pred(snapshot) holds; the snapshot, or None at the timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            snap = self.poll(host)
            if pred(snap):
                return snap
            time.sleep(poll_s)
        return None

    def stop(self, host: str) -> dict:
        """Stop one host's agent and processes: exit codes, crashed, recordings."""
        if host not in self.stopped:
            self.stopped[host] = self.call(host, "stop", timeout_s=90.0)
        return self.stopped[host]

    def close(self) -> None:
        for host in ("vehicle", "edge"):
            if host in self.agents:
                self.agents[host].close()
        if self.proxy_proc is not None and self.proxy_proc.poll() is None:
            self.proxy_proc.terminate()
            try:
                self.proxy_proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proxy_proc.kill()
                self.proxy_proc.wait()
        if self.proxy_proc is not None:
            self.proxy_proc.stdout.close()
            self._proxy_log.close()
        self.ns.destroy()


# -- what the tests read in a snapshot ------------------------------------------------


def mission(snap: dict) -> dict:
    return snap["latest"].get("mission", {})


def speed(snap: dict) -> float:
    return abs(snap["latest"].get("state", {}).get("v", 0.0))


def vehicle_tokens(snap: dict, vehicle: str = "amr1") -> set[str]:
    """The services of the vehicle host whose tokens are up."""
    prefix = f"fleet/{vehicle}/alive/"
    return {t[len(prefix):] for t in snap["tokens"] if t.startswith(prefix)} & {"vehicle_sim", "threat",
                                                                                  "local_planner"}
