"""Start a deployment descriptor's processes, watch them, stop them cleanly.

`steerstack launch DESCRIPTOR` and the Python API (`Deployment`, used by the
demo and the integration tests). Start order: the router (when the descriptor
starts one), then each [[process]] in file order; a process counts as started
when its liveliness token `fleet/{vehicle}/alive/{service}` is up for every
vehicle it serves. Stop order is the reverse, SIGINT first, SIGKILL after a
timeout. Children are started with subprocess (a Zenoh session must never
cross a fork) in their own process group, so a terminal Ctrl-C reaches only
the launcher, which then stops them in order. A launcher that dies without
stopping them (SIGKILL) takes them with it: each child arms a parent-death
SIGTERM for itself (common/lifeline.py), and all are forked from one
long-lived thread because that signal follows the forking thread.

A descriptor with `[[host]]` tables has a router per host (docs/deploy.md): a
launch starts the routers of the hosts it runs (all, or the one `--host
vehicle:amr1` names), each vehicle router linked to the edge routers, and every
process connects to its own host's router in client mode.

A run is named `<scenario or descriptor>-<UTC time>`; each child's output goes
to `recordings/<run>/logs/<name>.log` and the recorder (any process of the
`recorder` service) is told to write `recordings/<run>.mcap` (with hosts:
`recordings/<run>-<process>.mcap`, one per recorder) and to store the
descriptor in it.
"""

from __future__ import annotations

import argparse
import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from common import keys, lifeline, logs
from common.bus import Bus, BusConfig
from common.config import ConfigError
from common.scenario import Scenario, load_scenario
from deploy.scheduling import apply as apply_scheduling
from deploy.scheduling import demote as demote_scheduling
from deploy.descriptor import (
    Descriptor,
    HostSpec,
    ProcessSpec,
    join_endpoint,
    load_descriptor,
    local_endpoint,
    module_exists,
    override,
    router_zid,
    split_endpoint,
)
from deploy.router import host_router_config

REPO_ROOT = Path(__file__).resolve().parent.parent
ROUTER_START_TIMEOUT_S = 10.0
LOG_TAIL_LINES = 15

# on_progress(name, event, seconds since that process was started); events: "starting", "alive".
ProgressCallback = Callable[[str, str, float], None]


RUN_DIR_ENV = "STEERSTACK_RUN_DIR"  # the run directory, given to every child


class LaunchError(RuntimeError):
    """A process did not start: it exited, or its liveliness token did not appear in time."""


@dataclass
class Child:
    name: str
    argv: list[str]
    log_path: Path
    alive_keys: list[str]
    start_timeout_s: float
    scheduling: str = "normal"
    is_router: bool = False
    ready: Callable[[], bool] | None = None  # started: its tokens are up (a router: it accepts connections)
    popen: subprocess.Popen | None = None
    killed: bool = False  # ended on purpose with Deployment.kill
    stop_requested: bool = False  # the launcher sent SIGINT; an exit before that is a crash
    forced: bool = False  # needed SIGKILL to stop

    @property
    def returncode(self) -> int | None:
        return None if self.popen is None else self.popen.poll()


@dataclass
class _Liveliness:
    """The liveliness tokens currently up, fed by a liveliness subscriber."""

    up: set[str] = field(default_factory=set)
    changed: threading.Condition = field(default_factory=threading.Condition)

    def update(self, key: str, alive: bool) -> None:
        with self.changed:
            (self.up.add if alive else self.up.discard)(key)
            self.changed.notify_all()

    def all_up(self, wanted: list[str]) -> bool:
        with self.changed:
            return all(k in self.up for k in wanted)


class _ForkThread:
    """The one thread every child is forked from; it lives as long as the launcher process.

    The kernel sends a child's parent-death signal when the thread that
    forked it exits, not the process: a child started from a caller's
    short-lived thread would be stopped when that thread ends.
    """

    def __init__(self) -> None:
        self._jobs: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def popen(self, argv: list[str], **kwargs) -> subprocess.Popen:
        with self._lock:
            if self._thread is None:
                self._thread = threading.Thread(target=self._serve, name="launcher-fork", daemon=True)
                self._thread.start()
        done: Future = Future()
        self._jobs.put((done, argv, kwargs))
        return done.result()

    def _serve(self) -> None:
        while True:
            done, argv, kwargs = self._jobs.get()
            try:
                done.set_result(subprocess.Popen(argv, **kwargs))
            except BaseException as exc:  # handed to the caller, e.g. a missing executable
                done.set_exception(exc)


_FORK_THREAD = _ForkThread()


def free_port(host: str) -> int:
    """A port free right now on `host` (the router binds it a moment later)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def tcp_reachable(host: str, port: int, timeout_s: float = 0.5) -> bool:
    # A router listening on all interfaces is reached through loopback.
    host = {"0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def log_tail(path: Path, lines: int = LOG_TAIL_LINES) -> str:
    try:
        text = path.read_text(errors="replace")
    except FileNotFoundError:
        return "(no log)"
    return "\n".join(text.splitlines()[-lines:]) or "(empty log)"


def run_name(desc: Descriptor) -> str:
    base = Path(desc.scenario).stem if desc.scenario else desc.name or "run"
    return f"{base}-{time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())}"


class Deployment:
    """The processes of one descriptor; as a context manager, leaving the block stops them.

    Usage is in deploy/README.md ("What a launch does").
    """

    def __init__(
        self,
        descriptor: Descriptor,
        *,
        run: str | None = None,
        recordings_dir: Path = Path("recordings"),
        host: str | None = None,
        stop_timeout_s: float = 10.0,
        on_progress: ProgressCallback | None = None,
    ) -> None:
        self.descriptor = descriptor
        self.scenario: Scenario | None = load_scenario(descriptor.scenario) if descriptor.scenario else None
        if self.scenario is not None and self.scenario.fleet:  # each vehicle must have its own start and mission
            unknown = [v for v in descriptor.vehicles if v not in self.scenario.vehicle_ids()]
            if unknown:
                raise ConfigError(f"vehicles {unknown} are not in the fleet of scenario {self.scenario.name!r} "
                                  f"({', '.join(self.scenario.vehicle_ids())})")
        self.run = run or run_name(descriptor)
        self.run_dir = Path(recordings_dir) / self.run
        self.log_dir = self.run_dir / "logs"
        self.mcap_path = Path(recordings_dir) / f"{self.run}.mcap"
        self.stop_timeout_s = stop_timeout_s
        self.on_progress = on_progress
        self.recordings: dict[str, Path] = {}  # recorder process -> its MCAP
        # With [[host]]: the hosts this launch runs, edge first, and each one's router listen endpoint.
        self.hosts: list[HostSpec] = []
        self.router_endpoints: dict[str, str] = {}
        if descriptor.host:
            try:
                chosen = [descriptor.host_named(host)] if host else list(descriptor.host)
            except ValueError as exc:
                raise ConfigError(str(exc)) from None
            self.hosts = sorted(chosen, key=lambda h: h.role != "edge")
            self.starts_router = True
            # (process, the host it runs on): a vehicle process runs once per vehicle host.
            self.placed = [(p, h) for h in self.hosts for p in descriptor.processes_on(h)]
            self.router_endpoint = self.hosts[0].router
        else:
            if host not in (None, "vehicle", "edge"):
                raise ConfigError(f"--host {host!r}: descriptor {descriptor.name!r} declares no [[host]]; "
                                  "give vehicle or edge")
            # One router, on the edge host: a vehicle-host launch connects to it.
            self.starts_router = descriptor.bus.start_router and host in (None, "edge")
            self.placed = [(p, None) for p in descriptor.process if host is None or p.host == host]
            self.router_endpoint = descriptor.bus.router
        self.processes = [p for p, _ in self.placed]
        self.children: list[Child] = []
        self._bus: Bus | None = None
        self._liveliness = _Liveliness()

    # -- start ---------------------------------------------------------------
    def start(self) -> None:
        """Start the router and every process, each after the previous is alive.

        Raises LaunchError (naming the process, with its log tail); call
        stop() afterwards either way (the `with` block does).
        """
        for proc in self.processes:
            if proc.command:
                self._program(proc)  # raises LaunchError naming an executable that is not there
            elif not module_exists(proc.module_name):
                raise LaunchError(f"process {proc.name!r}: module {proc.module_name} not found")
        self.log_dir.mkdir(parents=True, exist_ok=True)
        if self.hosts:
            self._start_host_routers()
        else:
            self._start_router()
        bus = self.descriptor.bus
        mode = "client" if self.hosts else "peer"  # with hosts nothing links past its host's router
        own_endpoint = local_endpoint(self.router_endpoint)
        own = (BusConfig.from_flags(config_file=bus.zenoh_config, mode="client", connect=[own_endpoint],
                                    lease_ms=bus.lease_ms) if bus.zenoh_config
               else BusConfig(mode=mode, connect=[own_endpoint], lease_ms=bus.lease_ms))
        self._bus = Bus(own, logs.get("launcher"))
        self._bus.watch_alive(keys.alive_any(), self._liveliness.update)
        names = [p.name for p, _ in self.placed]
        for proc, on in self.placed:
            name = proc.name if names.count(proc.name) == 1 else f"{proc.name}@{on.name}"
            child = self._spawn(
                name,
                self._process_args(proc, on, name),
                alive_keys=self.descriptor.alive_keys(proc, on),
                start_timeout_s=proc.start_timeout_s,
                scheduling=proc.scheduling,
            )
            child.ready = lambda c=child: self._liveliness.all_up(c.alive_keys)
            self._wait_started(child)

    def _start_router(self) -> None:
        """The one router of a descriptor without hosts (when this launch starts it)."""
        host, port = split_endpoint(self.router_endpoint)
        if port == 0:
            if not self.starts_router:
                raise LaunchError(f"bus.router {self.router_endpoint}: port 0 needs a launch that starts the router")
            self.router_endpoint = join_endpoint(host, free_port(host), self.router_endpoint.split("/", 1)[0])
            port = split_endpoint(self.router_endpoint)[1]
        if self.starts_router:
            router = self._spawn(
                "router",
                [sys.executable, "-m", "deploy.router", "--listen", self.router_endpoint,
                 "--lease-ms", str(self.descriptor.bus.lease_ms),
                 *self._zenoh_config_args(self.descriptor.bus.router_zenoh_config)],
                alive_keys=[],
                start_timeout_s=ROUTER_START_TIMEOUT_S,
                scheduling=self.descriptor.bus.router_scheduling,
                is_router=True,
            )
            router.ready = lambda: tcp_reachable(host, port)
            self._wait_started(router)
        elif not tcp_reachable(host, port, timeout_s=2.0):
            raise LaunchError(f"no router reachable at {self.router_endpoint} (this launch does not start one)")

    def _start_host_routers(self) -> None:
        """A router per launched host, edge first; a vehicle router links to its edge routers.

        A vehicle router starts whether or not the edge is up (it keeps trying to link): the vehicle
        must run through a partition, and may well start in one.
        """
        for h in self.hosts:
            ip, port = split_endpoint(h.router)
            if port == 0:
                port = free_port({"0.0.0.0": "127.0.0.1", "::": "::1"}.get(ip, ip))
            self.router_endpoints[h.name] = join_endpoint(ip, port, h.router.split("/", 1)[0])
        self.router_endpoint = self.router_endpoints[self.hosts[0].name]
        for h in self.hosts:
            links = self.descriptor.links_of(h)
            connect = []
            for target in links:
                if target.name in self.router_endpoints and not target.address:
                    connect.append(local_endpoint(self.router_endpoints[target.name]))
                elif split_endpoint(target.reach)[1] == 0:
                    raise LaunchError(f"host {h.name!r} links to {target.name!r}, whose router has port 0 and "
                                      "is not started by this launch: give it a fixed port or an address")
                else:
                    connect.append(target.reach)
            config = self.run_dir / f"router-{h.name}.json5"
            config.write_text(host_router_config(
                h.zenoh_config or None, router_zid(h.name),
                keep_local=h.keep_local if h.role == "vehicle" else [],
                uplink_zids=[router_zid(t.name) for t in links]))
            listen = self.router_endpoints[h.name]
            name = "router" if len(self.hosts) == 1 else f"router-{h.name}"
            args = [sys.executable, "-m", "deploy.router", "--listen", listen, "--zenoh-config", str(config.resolve()),
                    "--lease-ms", str(self.descriptor.bus.lease_ms)]
            for ep in connect:
                args += ["--connect", ep]
            router = self._spawn(name, args, alive_keys=[], start_timeout_s=ROUTER_START_TIMEOUT_S,
                                 scheduling=h.scheduling, is_router=True)
            ip, port = split_endpoint(listen)
            router.ready = lambda ip=ip, port=port: tcp_reachable(ip, port)
            self._wait_started(router)

    def _program(self, proc: ProcessSpec) -> list[str]:
        """What runs the process: python -m its module, or its command (resolved, or LaunchError)."""
        if not proc.command:
            return [sys.executable, "-m", proc.module_name]
        exe = proc.command[0]
        if "/" in exe and not Path(exe).is_absolute() and self.descriptor.source:
            exe = str(Path(self.descriptor.source).parent / exe)
        found = shutil.which(exe)
        if found is None:
            raise LaunchError(f"process {proc.name!r}: command {proc.command[0]!r} is not an executable file")
        return [found, *proc.command[1:]]

    def _process_args(self, proc: ProcessSpec, on: HostSpec | None = None, name: str = "") -> list[str]:
        args = self._program(proc)
        for v in self.descriptor.vehicles_on(proc, on):
            args += ["--vehicle", v]
        # A Zenoh config file (its TLS identity) says the mode itself: client, for the access control.
        mode = self._zenoh_config_args(proc.zenoh_config or self.descriptor.bus.zenoh_config) \
            or ["--mode", self.descriptor.bus.mode]
        router = local_endpoint(self.router_endpoints[on.name]) if on is not None else self.router_endpoint
        args += ["--connect", router, *mode, "--lease-ms", str(self.descriptor.bus.lease_ms)]
        recorder = proc.module_name == "services.recorder"  # whatever service name it answers to
        if self.scenario is not None:  # a fleet scenario too: each service reads its vehicles' views
            args += ["--scenario", self.scenario.source]
        if recorder:
            out = self.mcap_path if on is None else self.mcap_path.with_name(f"{self.run}-{name}.mcap")
            self.recordings[name or proc.name] = out
            if on is not None and len(self.recordings) == 1:
                self.mcap_path = out  # the first recorder's is the run's recording
            args += ["--out", str(out)]
            if self.descriptor.source:
                args += ["--descriptor", self.descriptor.source]
        return args + list(proc.args)

    @staticmethod
    def _zenoh_config_args(path: str) -> list[str]:
        return ["--zenoh-config", str(Path(path).resolve())] if path else []

    def _spawn(self, name: str, args: list[str], alive_keys: list[str], start_timeout_s: float,
               scheduling: str = "normal", is_router: bool = False) -> Child:
        child = Child(name, args, self.log_dir / f"{name}.log", alive_keys, start_timeout_s,
                      scheduling=scheduling, is_router=is_router)
        self._popen(child)
        self.children.append(child)
        return child

    def _popen(self, child: Child) -> None:
        name, scheduling = child.name, child.scheduling
        env = dict(os.environ, PYTHONUNBUFFERED="1", **lifeline.parent_pid_env())
        # Where a service may keep state across its restarts within this run (the mission manager's
        # --state-dir default): an environment variable, so a process that knows nothing of it is unaffected.
        env[RUN_DIR_ENV] = str(self.run_dir.resolve())
        # Children import the stack from this checkout even when it is not installed.
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO_ROOT), env.get("PYTHONPATH", "")) if p)
        if self.on_progress:
            self.on_progress(name, "starting", 0.0)
        with open(child.log_path, "ab") as log:
            child.popen = _FORK_THREAD.popen(
                child.argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT, env=env, process_group=0
            )
        refused = apply_scheduling(child.popen.pid, scheduling)
        if refused:
            log_line = f"launcher: {name} asked for {scheduling} scheduling: {refused}\n"
            with open(child.log_path, "a") as log:
                log.write(log_line)

    def _wait_started(self, child: Child) -> None:
        t0 = time.monotonic()
        while not child.ready():
            if child.returncode is not None:
                raise LaunchError(
                    f"{child.name} exited with code {child.returncode} while starting; "
                    f"{child.log_path}:\n{log_tail(child.log_path)}"
                )
            if time.monotonic() - t0 > child.start_timeout_s:
                raise LaunchError(
                    f"{child.name} did not come up within {child.start_timeout_s:g} s "
                    f"(waiting for {', '.join(child.alive_keys) or 'its listener'}); "
                    f"{child.log_path}:\n{log_tail(child.log_path)}"
                )
            with self._liveliness.changed:
                self._liveliness.changed.wait(0.05)
        if self.on_progress:
            self.on_progress(child.name, "alive", time.monotonic() - t0)

    # -- while running -----------------------------------------------------------
    @property
    def bus(self) -> Bus:
        if self._bus is None:
            raise RuntimeError("the deployment is not started")
        return self._bus

    def child(self, name: str) -> Child:
        for c in self.children:
            if c.name == name:
                return c
        raise KeyError(f"no process {name!r}; started: {[c.name for c in self.children]}")

    def alive(self) -> dict[str, bool]:
        """Per started process: running, and (for services) all its liveliness tokens up."""
        return {
            c.name: c.returncode is None and self._liveliness.all_up(c.alive_keys) for c in self.children
        }

    def alive_tokens(self) -> set[str]:
        """The liveliness tokens `fleet/*/alive/*` this launch's session sees now (any host's)."""
        with self._liveliness.changed:
            return set(self._liveliness.up)

    def crashed(self) -> list[str]:
        """Processes that died before being asked to stop, or stopped with a non-zero code.

        Processes ended on purpose with kill() are not counted.
        """
        return [
            c.name
            for c in self.children
            if not c.killed and c.returncode is not None and (not c.stop_requested or c.returncode != 0)
        ]

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Signal one process on purpose (fault tests); its exit is then not a crash."""
        c = self.child(name)
        c.killed = True
        if c.returncode is None:
            c.popen.send_signal(sig)

    def restart(self, name: str) -> float:
        """Start again a process ended with kill() (same command line, its log appended); returns once it
        is up again (its tokens, a router's listener), raising LaunchError as start() does. Returns the
        seconds from the restart to up."""
        c = self.child(name)
        if not c.killed and c.returncode is None:
            raise LaunchError(f"{name} is still running: kill() it first")
        try:
            c.popen.wait(self.stop_timeout_s)  # a signal just sent is not yet an exit
        except subprocess.TimeoutExpired:
            raise LaunchError(f"{name} did not exit after kill()") from None
        t0 = time.monotonic()
        self._popen(c)
        c.killed = c.stop_requested = c.forced = False
        self._wait_started(c)
        return time.monotonic() - t0

    def wait(self, until: Callable[[], bool] | None = None, timeout_s: float | None = None, poll_s: float = 0.1) -> str:
        """Block until `until()` is true ("condition"), the timeout ("timeout") or a crash ("crashed")."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            if self.crashed():
                return "crashed"
            if until is not None and until():
                return "condition"
            if deadline is not None and time.monotonic() >= deadline:
                return "timeout"
            time.sleep(poll_s)

    # -- stop ----------------------------------------------------------------
    def stop(self) -> dict[str, int]:
        """Stop every process in reverse start order; returns each one's exit code."""
        routers = [c for c in self.children if c.is_router]
        for c in self.children:  # no real-time thread left to starve the others while they close
            if c.returncode is None:
                demote_scheduling(c.popen.pid)
        for c in reversed([c for c in self.children if not c.is_router]):
            self._stop_child(c)
        # The launcher's own session goes before the router it is linked through.
        if self._bus is not None:
            self._bus.close()
            self._bus = None
        for c in reversed(routers):  # vehicle routers before the edge router they link to
            self._stop_child(c)
        return {c.name: c.returncode for c in self.children}

    def _stop_child(self, c: Child) -> None:
        if c.returncode is not None:
            return
        c.stop_requested = True
        c.popen.send_signal(signal.SIGINT)
        try:
            c.popen.wait(self.stop_timeout_s)
        except subprocess.TimeoutExpired:
            c.forced = True
            c.popen.kill()
            c.popen.wait()

    def failure_report(self) -> list[str]:
        """One paragraph per crashed process: what happened and the tail of its log."""
        out = []
        for name in self.crashed():
            c = self.child(name)
            if c.forced:
                what = f"did not stop within {self.stop_timeout_s:g} s and was killed"
            elif not c.stop_requested:
                what = f"died early with exit code {c.returncode}"
            else:
                what = f"exited with code {c.returncode}"
            out.append(f"{name} {what}; {c.log_path}:\n{log_tail(c.log_path)}")
        return out

    def __enter__(self) -> "Deployment":
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


# -- steerstack launch -------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack launch", description="start the processes of a deployment descriptor")
    p.add_argument("descriptor", help="descriptor name (default, fleet) or path to a .toml")
    p.add_argument("--scenario", help="scenario name or path (overrides the descriptor's)")
    p.add_argument("--vehicle", action="append", help="vehicle id (overrides the descriptor's list); repeatable")
    p.add_argument("--host", help="start only this host's router and processes: vehicle | edge, or with [[host]] "
                                  "tables ROLE:NAME, e.g. vehicle:amr1 (docs/deploy.md)")
    p.add_argument("--threat", help="swap the threat implementation of the descriptor's threat service "
                                    "(docs/threat-models.md)")
    p.add_argument("--timeout", type=float, help="stop after this many seconds (default: run until Ctrl-C)")
    p.add_argument("--recordings", type=Path, default=Path("recordings"), help="where runs land")
    return p


def fleet_vehicles(scenario: str | None) -> list[str]:
    """A fleet scenario given on the command line names the vehicles to serve ([] otherwise: the descriptor's)."""
    return load_scenario(scenario).vehicle_ids() if scenario else []


def progress_printer(console):
    """An on_progress callback that prints one line per started process."""

    def show(name: str, event: str, elapsed_s: float) -> None:
        if event == "starting":
            console.print(f"[dim]starting[/dim] {name} ...")
        else:
            console.print(f"[green]alive[/green]    {name} [dim]({elapsed_s:.1f} s)[/dim]")

    return show


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    from rich.console import Console
    from rich.table import Table

    args = parser().parse_args(argv)
    console = Console(stderr=True)
    logs.configure("warning")
    try:
        desc = override(load_descriptor(args.descriptor), scenario=args.scenario,
                        vehicles=args.vehicle or fleet_vehicles(args.scenario), threat=args.threat)
        dep = Deployment(desc, recordings_dir=args.recordings, host=args.host, on_progress=progress_printer(console))
    except ConfigError as exc:
        console.print(f"[red]launch: {exc}[/red]")
        return 2
    # Ctrl-C stops the launch even when SIGINT came in ignored (a background job of a non-interactive shell,
    # some CI runners): a launcher that cannot be interrupted leaves its processes running.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _interrupt)
    ended = "interrupted"
    try:
        with console.status(f"launching {desc.name} ({len(dep.processes)} processes)"):
            dep.start()
        console.print(f"[bold]running[/bold] {dep.run} via {dep.router_endpoint}; logs in {dep.log_dir}; Ctrl-C stops")
        tls = " --zenoh-config OPERATOR.json5" if dep.router_endpoint.startswith("tls/") else ""  # docs/security.md
        console.print(f"operator: steerstack mission status --connect {dep.router_endpoint}{tls}")
        ended = dep.wait(timeout_s=args.timeout)
    except KeyboardInterrupt:
        pass
    except LaunchError as exc:
        ended = "start failed"
        console.print(f"[red]{exc}[/red]")
    finally:
        # A second Ctrl-C must not cut the orderly stop short.
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        with console.status("stopping"):
            codes = dep.stop()
    table = Table(title=f"launch ended: {ended}", caption=dep.run)
    for col in ("process", "exit code", "status"):
        table.add_column(col)
    crashed = set(dep.crashed())
    for name, rc in codes.items():
        table.add_row(name, str(rc), "[red]crashed[/red]" if name in crashed else "ok")
    console.print(table)
    if dep.mcap_path.exists():
        console.print(f"recording: {dep.mcap_path}")
    for paragraph in dep.failure_report():
        console.print(f"[red]{paragraph}[/red]", highlight=False)
    return 1 if crashed or ended == "start failed" else 0
