"""Zenoh session helpers: the only module besides service shells that talks Zenoh.

Facts measured on this machine shape the defaults (docs/design.md, "Zenoh: facts and defaults"):
listeners pinned to loopback, multicast scouting off, a 1 s lease so a cut
link is noticed, DROP congestion control on control-loop keys, sessions
closed explicitly, and children started with subprocess, never fork.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable, Collection, Literal, TypeVar

import msgspec
import zenoh

from common import keys, schemas, wire

T = TypeVar("T", bound=msgspec.Struct)


class BusConfig(msgspec.Struct, frozen=True):
    """How a process joins the Zenoh network (a deployment descriptor's [bus], or a service's flags).

    Without `config_file` every field below is the configuration (the defaults are
    this project's: loopback listener, scouting off, 1 s lease). With
    `config_file`, that whole Zenoh config (JSON5: TLS, access control, ...) is
    the base and only the fields named in `explicit` are imposed on it.
    """

    mode: Literal["peer", "client", "router"] = "peer"
    connect: list[str] = []
    listen: list[str] = msgspec.field(default_factory=lambda: ["tcp/127.0.0.1:0"])
    lease_ms: int = msgspec.field(default=1000)
    multicast_scouting: bool = False
    config_file: str = ""
    explicit: tuple[str, ...] = ()  # with config_file: the fields given on top of it

    def __post_init__(self) -> None:
        if not 100 <= self.lease_ms <= 60_000:
            raise ValueError(f"lease_ms={self.lease_ms} must be in [100, 60000]")
        if self.mode == "client" and not self.connect and not self.config_file:
            raise ValueError("mode 'client' needs at least one connect endpoint")
        if self.config_file:
            if not Path(self.config_file).is_file():
                raise ValueError(f"zenoh config {self.config_file}: no such file")
            try:
                zenoh.Config.from_file(self.config_file)
            except Exception as exc:  # zenoh raises its own error type for a malformed file
                raise ValueError(f"zenoh config {self.config_file}: {exc}") from None

    @classmethod
    def from_flags(cls, config_file: str | Path | None = None, mode: str | None = None,
                   connect: list[str] | None = None, listen: list[str] | None = None,
                   lease_ms: int | None = None) -> BusConfig:
        """A service's command line: a flag left out keeps the config file's value, or our default."""
        given = dict(mode=mode, connect=connect or None, listen=listen or None, lease_ms=lease_ms)
        given = {k: v for k, v in given.items() if v is not None}
        return cls(**given, config_file=str(config_file or ""), explicit=tuple(given) if config_file else ())


def zenoh_config(cfg: BusConfig) -> zenoh.Config:
    if cfg.config_file:
        conf = zenoh.Config.from_file(cfg.config_file)
        imposed = set(cfg.explicit)
    else:
        conf = zenoh.Config()
        imposed = {"mode", "connect", "listen", "lease_ms", "multicast_scouting"}
    if "mode" in imposed:
        conf.insert_json5("mode", msgspec.json.encode(cfg.mode).decode())
    if "connect" in imposed:
        conf.insert_json5("connect/endpoints", msgspec.json.encode(cfg.connect).decode())
    if "listen" in imposed and cfg.mode != "client":
        conf.insert_json5("listen/endpoints", msgspec.json.encode(cfg.listen).decode())
    if "multicast_scouting" in imposed:
        conf.insert_json5("scouting/multicast/enabled", "true" if cfg.multicast_scouting else "false")
    if "lease_ms" in imposed:
        conf.insert_json5("transport/link/tx/lease", str(cfg.lease_ms))
        # Keep-alives several times per lease so a live but idle link never expires.
        conf.insert_json5("transport/link/tx/keep_alive", "4")
    return conf


class Bus:
    """A Zenoh session plus the few patterns every service uses.

    Subscriptions decode with `wire.decode_for_key` (schema, invariants,
    header vehicle = key vehicle); a rejected sample is dropped, logged with
    the key and the error and counted in `dropped`, and the callback never
    sees it, so a bad peer cannot crash a service.
    """

    def __init__(self, cfg: BusConfig, log) -> None:
        self.cfg = cfg
        self.log = log
        self.session = zenoh.open(zenoh_config(cfg))
        self._entities: list = []
        self._lock = threading.Lock()
        self.dropped: dict[str, int] = {}

    # -- publish ---------------------------------------------------------
    def publisher(self, key: str, *, control_loop: bool = True, express: bool = False):
        pub = self.session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.DROP if control_loop else zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.REAL_TIME if express else zenoh.Priority.DATA,
            express=express,
        )
        self._entities.append(pub)
        return Publisher(pub)

    # -- subscribe -------------------------------------------------------
    def subscribe(self, key: str, type_: type[T], callback: Callable[[T], None],
                  vehicles: Collection[str] | None = None):
        """Decode each sample of `key` as `type_` and hand it to `callback`; a malformed one is dropped, logged and
        counted (common/wire.py). With `vehicles`, a sample whose key names another vehicle is skipped unread: a
        fleet-mode process's wildcard subscription (`fleet/*/...`) also carries the vehicles other processes
        serve, and decoding their tiles would cost as much as its own."""
        wanted = frozenset(vehicles) if vehicles is not None else None

        def on_sample(sample: zenoh.Sample) -> None:
            key_expr = str(sample.key_expr)  # the concrete key, also under a wildcard subscription
            if wanted is not None:
                parsed = keys.parse(key_expr)
                if parsed is None or parsed[0] not in wanted:
                    return
            if not wire.deliver(key_expr, sample.payload.to_bytes(), type_, callback, self.log):
                self._count_drop(key_expr)

        sub = self.session.declare_subscriber(key, on_sample)
        self._entities.append(sub)
        return sub

    def subscribe_raw(self, key: str, callback: Callable[[zenoh.Sample], None]):
        sub = self.session.declare_subscriber(key, callback)
        self._entities.append(sub)
        return sub

    def _count_drop(self, key: str) -> None:
        with self._lock:
            self.dropped[key] = self.dropped.get(key, 0) + 1

    # -- liveliness --------------------------------------------------------
    def declare_alive(self, key: str):
        token = self.session.liveliness().declare_token(key)
        self._entities.append(token)
        return token

    def watch_alive(self, key_expr: str, callback: Callable[[str, bool], None]):
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(key_expr, on_sample, history=True)
        self._entities.append(sub)
        return sub

    def alive_now(self, key_expr: str, timeout_s: float = 1.0) -> list[str]:
        replies = self.session.liveliness().get(key_expr, timeout=timeout_s)
        return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)

    # -- queries -----------------------------------------------------------
    def queryable(self, key: str, req_type: type[T], handler: Callable[[T], msgspec.Struct]):
        """Serve `key`: decode the body as `req_type`, reply with the handler's Struct.

        A malformed request gets an error reply naming what is wrong.
        """

        def on_query(query: zenoh.Query) -> None:
            try:
                body = query.payload.to_bytes() if query.payload is not None else b""
                req = wire.decode_for_key(key, body, req_type)
            except wire.DECODE_ERRORS as exc:
                self.log.warning("query_rejected", key=key, error=str(exc))
                query.reply_err(f"malformed {req_type.__name__}: {exc}".encode())
                return
            try:
                reply = handler(req)
            except Exception as exc:
                self.log.exception("query_failed", key=key)
                query.reply_err(f"{type(exc).__name__}: {exc}".encode())
                return
            query.reply(key, schemas.encode(reply))

        q = self.session.declare_queryable(key, on_query)
        self._entities.append(q)
        return q

    def request(self, key: str, body: msgspec.Struct, reply_type: type[T], timeout_s: float = 5.0) -> T:
        """One query, one reply; raises RequestError when nobody answers, the answer is an error or malformed."""
        replies = self.session.get(key, payload=schemas.encode(body), timeout=timeout_s)
        for reply in replies:
            if reply.ok is not None:
                try:
                    return wire.decode_for_key(str(reply.ok.key_expr), reply.ok.payload.to_bytes(), reply_type)
                except wire.DECODE_ERRORS as exc:
                    raise RequestError(f"{key}: malformed {reply_type.__name__}: {exc}") from exc
            raise RequestError(f"{key}: {reply.err.payload.to_bytes().decode(errors='replace')}")
        raise RequestError(f"{key}: no reply within {timeout_s} s")

    # -- lifetime ----------------------------------------------------------
    def close(self) -> None:
        for ent in reversed(self._entities):
            try:
                ent.undeclare()
            except Exception:
                pass
        self._entities.clear()
        if not self.session.is_closed():
            self.session.close()


class RequestError(RuntimeError):
    pass


class Publisher:
    """Encodes a Struct and puts it; counts what it sent (recorder cross-check)."""

    def __init__(self, pub) -> None:
        self._pub = pub
        self.sent = 0

    def put(self, msg: msgspec.Struct) -> None:
        self._pub.put(schemas.encode(msg))
        self.sent += 1

    def put_bytes(self, data: bytes) -> None:
        self._pub.put(data)
        self.sent += 1
