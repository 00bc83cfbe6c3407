"""The link proxy on loopback against an echo server: forwards in order, delays, stalls, cuts and heals."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from deploy.link_proxy import LinkProxy, ProxyControl, _command

pytestmark = [pytest.mark.distributed, pytest.mark.timeout(60)]


@pytest.fixture
def echo():
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            threading.Thread(target=pump, args=(conn,), daemon=True).start()

    def pump(conn: socket.socket) -> None:
        with conn:
            while data := conn.recv(4096):
                conn.sendall(data)

    threading.Thread(target=serve, daemon=True).start()
    yield server.getsockname()[:2]
    server.close()


@pytest.fixture
def proxy(echo):
    p = LinkProxy(("127.0.0.1", 0), echo, seed=1).start()
    yield p
    p.close()


def roundtrip(sock: socket.socket, payload: bytes) -> bytes:
    sock.sendall(payload)
    got = b""
    while len(got) < len(payload):
        chunk = sock.recv(65536)
        if not chunk:
            break
        got += chunk
    return got


def test_bytes_pass_in_order_with_delay_and_stalls_and_are_counted(proxy):
    proxy.set(delay_s=0.05, loss=0.5, stall_s=0.05)
    sent = 0
    with socket.create_connection(proxy.address, timeout=10) as s:
        for i in range(20):
            payload = f"frame {i} ".encode() * 100
            assert roundtrip(s, payload) == payload
            sent += len(payload)
    # The proxy counts a chunk once it is sent, so the echo's last chunk can reach us a moment before its count.
    deadline = time.monotonic() + 5.0
    while (stats := proxy.stats())["up"]["bytes"] != stats["down"]["bytes"] and time.monotonic() < deadline:
        time.sleep(0.01)
    assert stats["up"]["bytes"] == stats["down"]["bytes"] == sent
    assert stats["up"]["stalls"] > 0


def test_a_cut_passes_nothing_and_closes_nothing_until_the_heal_closes_what_lived_through_it(proxy):
    with socket.create_connection(proxy.address, timeout=10) as s:
        assert roundtrip(s, b"before") == b"before"
        proxy.cut()
        s.sendall(b"lost")
        s.settimeout(0.5)
        with pytest.raises(TimeoutError):  # neither an answer nor a close: a dead link
            s.recv(100)
        assert proxy.stats()["up"]["discarded_bytes"] == 4
        proxy.heal()
        s.settimeout(5)
        try:
            assert s.recv(100) == b""  # closed at the heal
        except ConnectionResetError:
            pass
    with socket.create_connection(proxy.address, timeout=10) as s:
        assert roundtrip(s, b"after") == b"after"


def test_bad_settings_and_commands_are_refused_with_the_reason(proxy):
    with pytest.raises(ValueError, match="loss"):
        proxy.set(loss=1.5)
    assert _command(proxy, '{"op": "jump"}') == {"ok": False, "error": "unknown op 'jump': set | cut | heal | stats"}
    assert _command(proxy, '{"op": "set", "delay_ms": 200, "loss": 0.05}')["stats"]["delay_s"] == 0.2
    with pytest.raises(FileNotFoundError):
        ProxyControl("/nonexistent/proxy.sock").send("stats")
