"""`steerstack view`: a live deployment, or a recording, in Foxglove over the Foxglove SDK's WebSocket server.

    steerstack view [--connect tcp/127.0.0.1:7447] [--host 127.0.0.1] [--port 8765]
    steerstack view FILE.mcap [--rate 1.0] [--loop]

Every message on `fleet/**` (live: joined through the router; a recording:
its raw channels, rotated continuations included) is re-published on a
Foxglove WebSocket server: each key as a JSON channel with the JSON Schema
the recorder records for it (services/recorder/channel_schema.py), plus the
derived `viz/{vehicle}/scene` and `viz/{vehicle}/sdf` topics as the SDK's
typed SceneUpdate and Grid channels (services/recorder/viz.py). Open the
printed ws:// address in Foxglove (Open connection, Foxglove WebSocket).

A recording's own viz channels are not replayed but derived again, the same
way as live. Playback starts when the first client subscribes, at `--rate`
times real time (0: as fast as possible), the server's time following the
recording's log time; both modes serve until SIGINT / SIGTERM.

`Relay` is the Zenoh-free part (raw samples in, Foxglove channels out, one
thread); `LiveView` is the Zenoh shell (callback -> queue -> one thread).
A payload that does not decode as its key's message type is dropped and
logged, and the viewer keeps going.
"""

from __future__ import annotations

import argparse
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import foxglove
import msgspec
import zenoh
from foxglove.channels import GridChannel, SceneUpdateChannel
from foxglove.messages import Grid, SceneUpdate
from foxglove.websocket import ServerListener
from mcap.writer import MCAP0_MAGIC

from common import keys, logs, wire
from common.bus import Bus, BusConfig
from common.clock import now_ns
from deploy.descriptor import split_endpoint
from recording.readback import open_records, recording_files
from services.recorder.channel_schema import ALIVE_SCHEMA, RECORDED_TYPES, AliveChange, schema_data, schema_name_of
from services.recorder.viz import VIZ_ROOT, Visualizer

SUBPROTOCOL = "foxglove.sdk.v1"  # the only one the SDK's server speaks
DEFAULT_PORT = 8765
DEFAULT_CONNECT = "tcp/127.0.0.1:7447"
_QUEUE_LIMIT = 10_000  # live samples waiting for the relay thread; past it new ones are dropped (and counted)
_TYPED_CHANNELS = {SceneUpdate: SceneUpdateChannel, Grid: GridChannel}


class ViewError(ValueError):
    """A bad argument or a server that cannot start; the text names what is wrong."""


class Relay:
    """Raw samples (`publish(key, payload, log_ns)`) onto Foxglove channels of `context`; one thread only."""

    def __init__(self, context: foxglove.Context, visualizer: Visualizer, log) -> None:
        self.context = context
        self.visualizer = visualizer
        self.log = log
        self._raw: dict[str, foxglove.Channel] = {}
        self._viz: dict[str, object] = {}
        self.published = 0  # raw messages re-published
        self.viz_published = 0
        self.dropped: dict[str, int] = {}  # key -> payloads that did not decode

    def advertise(self, key: str) -> foxglove.Channel:
        """The key's JSON channel (created on first use, so a client can subscribe before data flows)."""
        channel = self._raw.get(key)
        if channel is None:
            name = schema_name_of(key)
            schema = None if name is None else foxglove.Schema(name=name, encoding="jsonschema",
                                                                 data=schema_data(name))
            channel = self._raw[key] = foxglove.Channel(key, message_encoding="json", schema=schema,
                                                        context=self.context)
        return channel

    def advertise_viz(self, vehicle: str) -> None:
        """The vehicle's scene and grid channels, ahead of their first message."""
        for topic, message_type in ((f"{VIZ_ROOT}/{vehicle}/scene", SceneUpdate), (f"{VIZ_ROOT}/{vehicle}/sdf", Grid)):
            self._viz_channel(topic, message_type)

    def publish(self, key: str, payload: bytes, log_ns: int) -> None:
        problem = _decode_problem(key, payload)
        if problem:
            self.dropped[key] = self.dropped.get(key, 0) + 1
            self.log.warning("message_dropped", key=key, error=problem)
            return
        self.advertise(key).log(payload, log_time=log_ns)
        self.published += 1
        for viz in self.visualizer.observe(key, payload, log_ns):
            self._viz_channel(viz.topic, type(viz.message)).log(viz.message, log_time=viz.log_ns)
            self.viz_published += 1

    def _viz_channel(self, topic: str, message_type: type):
        channel = self._viz.get(topic)
        if channel is None:
            channel = self._viz[topic] = _TYPED_CHANNELS[message_type](topic, context=self.context)
        return channel


def _decode_problem(key: str, payload: bytes) -> str:
    """Why `payload` may not go out on `key` ("" when it may): it must decode for the key as its type
    (docs/wire-rules.md), or at least as JSON on a key without one."""
    name = schema_name_of(key)
    try:
        if name is None:
            msgspec.json.decode(payload)  # a schemaless JSON channel still needs JSON
        elif name == ALIVE_SCHEMA:
            msgspec.json.decode(payload, type=RECORDED_TYPES[name])
        else:
            wire.decode_for_key(key, payload, RECORDED_TYPES[name])
    except wire.DECODE_ERRORS as exc:
        return f"{name or 'JSON'}: {exc}"
    return ""


class _FirstSubscription(ServerListener):
    """Notes when a client first subscribes to any channel (the other callbacks: the protocol's no-ops)."""

    def __init__(self) -> None:
        self.event = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        self.event.set()


class Server:
    """The SDK's WebSocket server on its own context (the viewer's channels reach only it)."""

    def __init__(self, host: str, port: int, *, playback: bool = False) -> None:
        if not 0 <= port <= 65535:
            raise ViewError(f"--port {port}: must be in [0, 65535] (0: any free port)")
        self.context = foxglove.Context()
        self.subscribed = _FirstSubscription()
        capabilities = [foxglove.Capability.Time] if playback else []
        try:
            self._server = foxglove.start_server(name="steerstack", host=host, port=port, context=self.context,
                                                 capabilities=capabilities, server_listener=self.subscribed)
        except RuntimeError as exc:  # the SDK's FoxgloveError: bind or lookup failure
            raise ViewError(f"--host {host} --port {port}: cannot serve: {exc}") from None
        self.host = host

    @property
    def port(self) -> int:
        return self._server.port

    @property
    def address(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def broadcast_time(self, log_ns: int) -> None:
        self._server.broadcast_time(log_ns)

    def stop(self) -> None:
        self._server.stop()


class LiveView:
    """The Zenoh shell: every sample on fleet/** and every liveliness change -> queue -> one relay thread."""

    def __init__(self, bus: Bus, relay: Relay) -> None:
        self.bus = bus
        self.relay = relay
        self._queue: queue.Queue = queue.Queue(maxsize=_QUEUE_LIMIT)
        self._thread = threading.Thread(target=self._drain, name="view-relay", daemon=True)
        self._subs: list = []
        self.overflow = 0  # samples dropped because the relay fell behind

    def start(self) -> None:
        self._thread.start()
        self._subs.append(self.bus.subscribe_raw(keys.ALL, self._on_sample))
        self._subs.append(self.bus.watch_alive(keys.alive_any(), self._on_alive))

    def stop(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self._subs.clear()
        self._queue.put(None)
        self._thread.join(timeout=10.0)

    def _enqueue(self, item) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.overflow += 1

    def _on_sample(self, sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self._enqueue((str(sample.key_expr), sample.payload.to_bytes(), now_ns()))

    def _on_alive(self, key: str, alive: bool) -> None:
        # As the recorder records it: {"alive": bool} on the token's key.
        self._enqueue((key, msgspec.json.encode(AliveChange(alive=alive)), now_ns()))

    def _drain(self) -> None:
        while (item := self._queue.get()) is not None:
            try:
                self.relay.publish(*item)
            except Exception:  # one bad sample must not end the viewer
                self.relay.log.exception("relay_failed", key=item[0])


class Viewer:
    """A running viewer: its WebSocket address, and `stop()`."""

    def __init__(self, server: Server, stop: Callable[[], None]) -> None:
        self.server = server
        self._stop = stop

    @property
    def address(self) -> str:
        return self.server.address

    def stop(self) -> None:
        self._stop()
        self.server.stop()


def _check_connect(endpoints: list[str]) -> None:
    for ep in endpoints:
        try:
            split_endpoint(ep)
        except ValueError as exc:
            raise ViewError(f"--connect: {exc}") from None


def start_live(connect: list[str], host: str = "127.0.0.1", port: int = DEFAULT_PORT,
               viz_rate_hz: float = 10.0, zenoh_config: Path | None = None) -> Viewer:
    """Serve the deployment reached through `connect` (router endpoints) until `stop()`; `zenoh_config` is a
    whole Zenoh config (a TLS identity that may subscribe widely: docs/security.md)."""
    _check_connect(connect)
    log = logs.get("view")
    visualizer = _visualizer(viz_rate_hz)
    server = Server(host, port)
    try:
        cfg = (BusConfig.from_flags(config_file=zenoh_config, connect=connect) if zenoh_config is not None
               else BusConfig(mode="peer", connect=connect))
        bus = Bus(cfg, log)
    except Exception as exc:  # zenoh refuses the configuration (ValueError: the config file's own problem)
        server.stop()
        raise ViewError(f"--connect {' '.join(connect)}: cannot join: {exc}") from None
    live = LiveView(bus, Relay(server.context, visualizer, log))
    live.start()

    def stop() -> None:
        live.stop()
        bus.close()

    return Viewer(server, stop)


def start_for_demo(router_endpoint: str, say: Callable[[str], None], port: int = DEFAULT_PORT) -> Viewer | None:
    """`steerstack demo --view`: the live viewer on the demo's router; says its address, or why there is none
    (the demo runs on without it)."""
    try:
        viewer = start_live([router_endpoint], port=port)
    except ViewError as exc:
        say(f"demo --view: no viewer: {exc}")
        return None
    say(f"Foxglove: open {viewer.address} (Open connection, Foxglove WebSocket)")
    return viewer


def _visualizer(viz_rate_hz: float) -> Visualizer:
    try:
        return Visualizer(max_rate_hz=viz_rate_hz)
    except ValueError as exc:
        raise ViewError(f"--viz-rate-hz: {exc}") from None


# --- playback ---------------------------------------------------------------------------


def _raw_records(paths: Iterable[Path]) -> Iterator[tuple[str, bytes, int]]:
    """(key, payload, log time) of every raw message, in log-time order per file; viz channels skipped."""
    for path in paths:
        for schema, channel, message in open_records(path):
            if channel.topic.startswith(f"{VIZ_ROOT}/") or (schema is not None and schema.name.startswith("foxglove.")):
                continue
            yield channel.topic, message.data, message.log_time


def _recorded_keys(paths: Iterable[Path]) -> set[str]:
    """The raw keys the files' summaries list (a file whose writer was killed has none: its keys appear with
    their first message)."""
    from mcap.reader import make_reader

    found: set[str] = set()
    for path in paths:
        with path.open("rb") as f:
            try:
                summary = make_reader(f).get_summary()
            except Exception:  # no summary: recovered while playing
                continue
            if summary is not None:
                found |= {c.topic for c in summary.channels.values() if not c.topic.startswith(f"{VIZ_ROOT}/")}
    return found


def play(paths: list[Path], relay: Relay, server: Server, rate: float, stop: threading.Event) -> int:
    """Publish the recording once at `rate` x real time (0: as fast as possible); returns messages played."""
    first_log = wall0 = None
    played = 0
    for key, payload, log_ns in _raw_records(paths):
        if stop.is_set():
            break
        if first_log is None:
            first_log, wall0 = log_ns, time.monotonic()
        if rate > 0:
            delay = wall0 + (log_ns - first_log) / 1e9 / rate - time.monotonic()
            if delay > 0 and stop.wait(delay):
                break
        server.broadcast_time(log_ns)
        relay.publish(key, payload, log_ns)
        played += 1
    return played


def _serve_recording(args, stop: threading.Event) -> int:
    if args.rate < 0:
        raise ViewError(f"--rate {args.rate}: must be >= 0 (0: as fast as possible)")
    if not args.recording.is_file():
        raise ViewError(f"{args.recording}: no such recording")
    with args.recording.open("rb") as f:
        if f.read(len(MCAP0_MAGIC)) != MCAP0_MAGIC:
            raise ViewError(f"{args.recording}: not an MCAP file")
    paths = recording_files(args.recording)
    log = logs.get("view", recording=str(args.recording))
    visualizer = _visualizer(args.viz_rate_hz)
    server = Server(args.host, args.port, playback=True)
    try:
        relay = Relay(server.context, visualizer, log)
        try:
            recorded = _recorded_keys(paths)
        except OSError as exc:
            raise ViewError(f"{args.recording}: cannot read: {exc}") from None
        for key in sorted(recorded):
            relay.advertise(key)
        for vehicle in sorted({keys.parse(k)[0] for k in recorded if keys.parse(k) is not None}):
            relay.advertise_viz(vehicle)
        print(f"serving {args.recording} ({len(paths)} file{'s' if len(paths) > 1 else ''}) at {server.address};"
              f" playback starts when a client subscribes (Ctrl-C quits)", flush=True)
        while not stop.is_set():
            if not server.subscribed.event.wait(0.2):
                continue
            relay.visualizer = _visualizer(args.viz_rate_hz)  # a loop starts again at the first log time
            played = play(paths, relay, server, args.rate, stop)
            print(f"played {played} messages ({relay.viz_published} viz), {sum(relay.dropped.values())} dropped",
                  flush=True)
            if not args.loop:
                break
        if not args.loop:
            stop.wait()  # keep the last state on screen until Ctrl-C
    finally:
        server.stop()
    return 0


def _serve_live(args, stop: threading.Event) -> int:
    connect = args.connect or [DEFAULT_CONNECT]
    _check_connect(connect)
    viewer = start_live(connect, args.host, args.port, args.viz_rate_hz, args.zenoh_config)
    try:
        for ep in connect:
            host, port = split_endpoint(ep)
            if not _reachable(host, port):
                print(f"nothing listens at {ep} yet; the viewer joins once a router does", file=sys.stderr)
        print(f"serving {' '.join(connect)} at {viewer.address} (Ctrl-C quits)", flush=True)
        stop.wait()
    finally:
        viewer.stop()
    return 0


def _reachable(host: str, port: int) -> bool:
    import socket

    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="steerstack view",
        description="serve a live deployment (--connect) or a recording (FILE.mcap) to Foxglove over WebSocket",
    )
    p.add_argument("recording", nargs="?", type=Path, help="MCAP recording to play back (its first file)")
    p.add_argument("--connect", action="append", default=[],
                   help=f"router endpoint of a live deployment (default {DEFAULT_CONNECT}); repeatable")
    p.add_argument("--zenoh-config", type=Path,
                   help="a whole Zenoh config (JSON5: the TLS identity for a secured router, docs/security.md)")
    p.add_argument("--host", default="127.0.0.1", help="address the WebSocket server binds (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"WebSocket port (default {DEFAULT_PORT}; 0: any)")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed x real time (0: as fast as possible)")
    p.add_argument("--loop", action="store_true", help="play the recording again and again")
    p.add_argument("--viz-rate-hz", type=float, default=10.0, help="scene and grid messages per vehicle, at most")
    p.add_argument("--log-level", default="warning", choices=["debug", "info", "warning", "error"])
    return p


def main(argv: list[str] | None = None) -> int:
    p = parser()
    args = p.parse_args(argv)
    if args.recording is not None and args.connect:
        p.error("give a recording or --connect, not both")
    if args.recording is None and (args.loop or args.rate != 1.0):
        p.error("--rate and --loop are for a recording")
    logs.configure(args.log_level)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        return _serve_recording(args, stop) if args.recording is not None else _serve_live(args, stop)
    except ViewError as exc:
        print(f"steerstack view: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
