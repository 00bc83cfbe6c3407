"""A userspace TCP proxy for the link between two routers: delay, loss and cuts on demand.

`tc netem` is not available on these machines, so the fault tests (tests/distributed/) put this
proxy on the vehicle-edge link. It forwards every connection accepted on `listen` to `target`
and, per direction:

- delay: each chunk read is written `delay_s` later, in order;
- loss: TCP never loses bytes, it retransmits them; a lost segment holds back everything behind it
  until the retransmission, at least the 200 ms minimum RTO on Linux. So with probability `loss` a
  chunk and all after it are held `stall_s` more (head-of-line blocking), which is what a lossy link
  does to a Zenoh link over TCP;
- cut: a dead link, not a closed one. Everything read either way is discarded and nothing is
  closed, so each router notices only by its lease; a connection opened during the cut is accepted
  and goes nowhere (the handshake times out). At heal the connections that lived through the cut
  are closed (both ends gave up on them already) and new ones are forwarded again.

`stats()` counts the bytes and chunks forwarded each way ("up": from the connecting side, the
vehicle router, to the target, the edge router). As a command (`python -m deploy.link_proxy`) it
takes JSON lines on a Unix socket (`--control PATH`): {"op": "set", "delay_ms": 200, "loss": 0.05},
{"op": "cut"}, {"op": "heal"}, {"op": "stats"}; each answers one JSON line. `ProxyControl` is the client.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

CHUNK = 65536
MIN_RTO_S = 0.2  # Linux's minimum retransmission timeout: the least a lost segment costs


@dataclass
class Shaping:
    delay_s: float = 0.0
    loss: float = 0.0  # probability that a chunk stalls the direction
    stall_s: float = MIN_RTO_S

    def __post_init__(self) -> None:
        if not 0.0 <= self.delay_s <= 60.0:
            raise ValueError(f"delay {self.delay_s} s must be in [0, 60]")
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"loss {self.loss} must be in [0, 1]")
        if not 0.0 <= self.stall_s <= 60.0:
            raise ValueError(f"stall {self.stall_s} s must be in [0, 60]")


@dataclass
class _Counters:
    bytes: int = 0
    chunks: int = 0
    stalls: int = 0
    discarded_bytes: int = 0


@dataclass
class _Conn:
    """One forwarded connection: the accepted socket, the one to the target (None while cut)."""

    client: socket.socket
    upstream: socket.socket | None
    doomed: bool = False  # lived through a cut: closed at heal
    closed: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock)

    def close(self) -> None:
        with self.lock:
            if self.closed:
                return
            self.closed = True
        for s in (self.client, self.upstream):
            if s is not None:
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                s.close()


class LinkProxy:
    def __init__(self, listen: tuple[str, int], target: tuple[str, int], seed: int = 0) -> None:
        self.target = target
        self._server = socket.create_server(listen, reuse_port=False)
        self.address = self._server.getsockname()[:2]
        self._shaping = Shaping()
        self._cut = False
        self._rng = random.Random(seed)
        self._lock = threading.Lock()
        self._conns: list[_Conn] = []
        self._counters = {"up": _Counters(), "down": _Counters()}
        self._stopped = threading.Event()
        self._accept_thread = threading.Thread(target=self._accept, name="link-proxy-accept", daemon=True)

    # -- control -----------------------------------------------------------
    def start(self) -> "LinkProxy":
        self._accept_thread.start()
        return self

    def set(self, delay_s: float = 0.0, loss: float = 0.0, stall_s: float = MIN_RTO_S) -> None:
        shaping = Shaping(delay_s, loss, stall_s)
        with self._lock:
            self._shaping = shaping

    def cut(self) -> None:
        with self._lock:
            self._cut = True
            for c in self._conns:
                c.doomed = True

    def heal(self) -> None:
        with self._lock:
            self._cut = False
            doomed = [c for c in self._conns if c.doomed]
            self._conns = [c for c in self._conns if not c.doomed]
        for c in doomed:
            c.close()

    @property
    def is_cut(self) -> bool:
        return self._cut

    def stats(self) -> dict:
        with self._lock:
            out = {d: vars(c).copy() for d, c in self._counters.items()}
            out["connections"] = sum(1 for c in self._conns if not c.closed)
            out["cut"] = self._cut
            out.update(delay_s=self._shaping.delay_s, loss=self._shaping.loss)
        return out

    def close(self) -> None:
        self._stopped.set()
        self._server.close()
        with self._lock:
            conns, self._conns = self._conns, []
        for c in conns:
            c.close()

    # -- forwarding ----------------------------------------------------------
    def _accept(self) -> None:
        while not self._stopped.is_set():
            try:
                client, _ = self._server.accept()
            except OSError:
                return
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            with self._lock:
                cut = self._cut
            upstream = None
            if not cut:
                try:
                    upstream = socket.create_connection(self.target, timeout=2.0)
                    upstream.settimeout(None)
                    upstream.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                except OSError:  # the target is down: the connecting side sees a refused link
                    client.close()
                    continue
            conn = _Conn(client, upstream, doomed=cut)
            with self._lock:
                self._conns.append(conn)
            self._pump(conn, client, upstream, "up")
            if upstream is not None:
                self._pump(conn, upstream, client, "down")

    def _pump(self, conn: _Conn, src: socket.socket, dst: socket.socket | None, direction: str) -> None:
        """A reader thread (shapes and queues each chunk) and a writer thread (sends it when due)."""
        due: deque = deque()
        ready = threading.Condition()

        def read() -> None:
            last_due = 0.0
            while True:
                try:
                    data = src.recv(CHUNK)
                except OSError:
                    data = b""
                with self._lock:
                    cut, shaping, counters = self._cut or conn.doomed, self._shaping, self._counters[direction]
                    stall = bool(data) and not cut and shaping.loss > 0 and self._rng.random() < shaping.loss
                    if cut:
                        counters.discarded_bytes += len(data)
                    elif data:
                        counters.stalls += stall
                if not data:
                    if not conn.doomed:  # a real close passes on; a close during a cut does not
                        with ready:
                            due.append((0.0, None))
                            ready.notify()
                    return
                if cut:
                    continue
                at = max(time.monotonic() + shaping.delay_s + (shaping.stall_s if stall else 0.0), last_due)
                last_due = at
                with ready:
                    due.append((at, data))
                    ready.notify()

        def write() -> None:
            while True:
                with ready:
                    while not due:
                        ready.wait()
                    at, data = due.popleft()
                if data is None or dst is None:
                    conn.close()
                    return
                wait = at - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                if conn.doomed:
                    continue  # cut while queued: lost with the link
                try:
                    dst.sendall(data)
                except OSError:
                    conn.close()
                    return
                with self._lock:
                    c = self._counters[direction]
                    c.bytes += len(data)
                    c.chunks += 1

        threading.Thread(target=read, name=f"link-proxy-{direction}-read", daemon=True).start()
        if dst is not None:
            threading.Thread(target=write, name=f"link-proxy-{direction}-write", daemon=True).start()


# -- the command and its control socket ------------------------------------------------


def _hostport(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} must look like HOST:PORT")
    return host, int(port)


def _serve_control(proxy: LinkProxy, path: Path, stop: threading.Event) -> None:
    if path.exists():
        path.unlink()
    server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    server.bind(str(path))
    server.listen()
    server.settimeout(0.2)
    try:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            with conn, conn.makefile("rw") as f:
                for line in f:
                    f.write(json.dumps(_command(proxy, line)) + "\n")
                    f.flush()
    finally:
        server.close()
        path.unlink(missing_ok=True)


def _command(proxy: LinkProxy, line: str) -> dict:
    try:
        cmd = json.loads(line)
        op = cmd.get("op")
        if op == "set":
            proxy.set(cmd.get("delay_ms", 0) / 1000.0, cmd.get("loss", 0.0),
                      cmd.get("stall_ms", MIN_RTO_S * 1000) / 1000.0)
        elif op == "cut":
            proxy.cut()
        elif op == "heal":
            proxy.heal()
        elif op != "stats":
            return {"ok": False, "error": f"unknown op {op!r}: set | cut | heal | stats"}
        return {"ok": True, "stats": proxy.stats()}
    except (ValueError, TypeError, AttributeError) as exc:
        return {"ok": False, "error": str(exc)}


class ProxyControl:
    """The client of a proxy's control socket (from any network namespace: it is a file)."""

    def __init__(self, path: str | Path, timeout_s: float = 5.0) -> None:
        self.path = str(path)
        self.timeout_s = timeout_s

    def send(self, op: str, **fields) -> dict:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(self.timeout_s)
            s.connect(self.path)
            with s.makefile("rw") as f:
                f.write(json.dumps({"op": op, **fields}) + "\n")
                f.flush()
                reply = json.loads(f.readline())
        if not reply.get("ok"):
            raise RuntimeError(f"link proxy {op}: {reply.get('error')}")
        return reply["stats"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m deploy.link_proxy", description=__doc__.splitlines()[0])
    p.add_argument("--listen", type=_hostport, required=True, help="HOST:PORT to accept connections on")
    p.add_argument("--target", type=_hostport, required=True, help="HOST:PORT to forward them to")
    p.add_argument("--control", type=Path, required=True, help="Unix socket for the JSON-line commands")
    p.add_argument("--seed", type=int, default=0, help="seed of the loss draws")
    args = p.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    proxy = LinkProxy(args.listen, args.target, seed=args.seed).start()
    print(json.dumps({"listening": list(proxy.address), "pid": os.getpid()}), flush=True)
    try:
        _serve_control(proxy, args.control, stop)
    finally:
        proxy.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
