"""The launcher against the real router and stand-in services (tests/integration/dummy_service.py).

Each test starts real processes on a free loopback port and stops them with
SIGINT; the stand-in declares its liveliness token through common.runner like
every service, and can be told to start slowly, crash or stop slowly.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from common import lifeline
from common.config import decode_mapping
from deploy.descriptor import Descriptor
from deploy.launcher import REPO_ROOT, Deployment, LaunchError

pytestmark = pytest.mark.integration

DUMMY = "tests.integration.dummy_service"


def descriptor(*processes: dict, vehicles=("a", "b")) -> Descriptor:
    """A descriptor of dummy processes; each dict is a [[process]] with `args` for the dummy."""
    procs = [
        {**p, "module": DUMMY, "args": ["--service-name", p["name"], *p.get("args", [])]} for p in processes
    ]
    return decode_mapping({"vehicles": list(vehicles), "process": procs, "name": "t"}, Descriptor)


def log_events(path: Path) -> dict[str, str]:
    """event -> timestamp of the structlog JSON lines in a child's log."""
    out = {}
    for line in path.read_text().splitlines():
        if line.startswith("{"):
            rec = json.loads(line)
            out[rec["event"]] = rec["timestamp"]
    return out


@pytest.mark.timeout(60)
def test_each_process_starts_after_the_previous_is_alive_and_all_stop_cleanly(tmp_path):
    events: list[tuple[str, str]] = []
    tokens_when_alive: dict[str, list[str]] = {}

    def on_progress(name: str, event: str, _elapsed_s: float) -> None:
        events.append((name, event))
        if event == "alive" and name != "router":
            # A loaded host can let one liveliness query come back empty (none answered in its 1 s): ask
            # again then. A partial answer is kept: that would be the defect this checks.
            for _ in range(5):
                tokens_when_alive[name] = dep.bus.alive_now(f"fleet/*/alive/{name}")
                if tokens_when_alive[name]:
                    break

    desc = descriptor({"name": "first", "args": ["--start-delay-s", "1.0"]}, {"name": "second", "vehicles": ["b"]})
    with Deployment(desc, recordings_dir=tmp_path, on_progress=on_progress) as dep:
        dep.start()
        assert events == [
            ("router", "starting"), ("router", "alive"),
            ("first", "starting"), ("first", "alive"),
            ("second", "starting"), ("second", "alive"),
        ]
        # Reported alive only once every token was up (first's comes a second late).
        assert tokens_when_alive == {
            "first": ["fleet/a/alive/first", "fleet/b/alive/first"], "second": ["fleet/b/alive/second"],
        }
        assert dep.router_endpoint.startswith("tcp/127.0.0.1:") and not dep.router_endpoint.endswith(":0")
        everyone = ["fleet/a/alive/first", "fleet/b/alive/first", "fleet/b/alive/second"]
        # One liveliness query can come back empty on a loaded host (its replies are gathered for 1 s):
        # ask until they answer, within a deadline.
        assert wait_for(lambda: dep.bus.alive_now("fleet/*/alive/*") == everyone, timeout_s=10.0), \
            dep.bus.alive_now("fleet/*/alive/*")
        assert dep.alive() == {"router": True, "first": True, "second": True}
        assert dep.wait(timeout_s=0.5) == "timeout"
        codes = dep.stop()
    assert codes == {"router": 0, "first": 0, "second": 0}
    assert dep.crashed() == [] and dep.failure_report() == []
    logs = {n: log_events(dep.log_dir / f"{n}.log") for n in ("first", "second")}
    assert logs["second"]["stopping"] < logs["first"]["stopping"]  # reverse start order
    assert (tmp_path / dep.run / "logs" / "router.log").exists()


@pytest.mark.timeout(60)
def test_a_child_that_dies_while_starting_stops_the_launch_and_is_named(tmp_path):
    desc = descriptor({"name": "ok"}, {"name": "broken", "args": ["--crash-at-start"]}, {"name": "never"})
    with Deployment(desc, recordings_dir=tmp_path) as dep:
        with pytest.raises(LaunchError, match=r"broken exited with code 3 while starting"):
            dep.start()
    assert [c.name for c in dep.children] == ["router", "ok", "broken"]  # `never` was not started
    assert dep.crashed() == ["broken"]
    assert dep.child("ok").returncode == 0


@pytest.mark.timeout(60)
def test_a_child_that_crashes_while_running_ends_the_wait_and_is_reported(tmp_path):
    desc = descriptor({"name": "steady"}, {"name": "flaky", "args": ["--crash-after-s", "0.5"]})
    with Deployment(desc, recordings_dir=tmp_path) as dep:
        dep.start()
        assert dep.wait(timeout_s=20) == "crashed"
        assert dep.crashed() == ["flaky"]
        assert dep.alive()["flaky"] is False
    assert dep.child("flaky").returncode == 3
    assert dep.crashed() == ["flaky"]
    (report,) = dep.failure_report()
    assert report.startswith("flaky died early with exit code 3")
    assert '"event": "started"' in report  # the tail of its log


@pytest.mark.timeout(60)
def test_a_child_whose_token_never_appears_times_out(tmp_path):
    desc = descriptor({"name": "slow", "args": ["--start-delay-s", "30"], "start_timeout_s": 1.0})
    with Deployment(desc, recordings_dir=tmp_path) as dep:
        with pytest.raises(LaunchError, match=r"slow did not come up within 1 s \(waiting for fleet/a/alive/slow"):
            dep.start()
        assert "started" not in log_events(dep.child("slow").log_path)  # gave up on it, did not wait it out


@pytest.mark.timeout(60)
def test_a_child_that_ignores_sigint_too_long_is_killed_and_reported(tmp_path):
    desc = descriptor({"name": "sticky", "args": ["--stop-delay-s", "20"]})
    with Deployment(desc, recordings_dir=tmp_path, stop_timeout_s=1.0) as dep:
        dep.start()
    assert dep.child("sticky").returncode == -signal.SIGKILL
    assert dep.child("router").returncode == 0
    assert dep.crashed() == ["sticky"]
    assert "did not stop within 1 s and was killed" in dep.failure_report()[0]


@pytest.mark.timeout(60)
def test_a_process_killed_on_purpose_is_not_a_crash(tmp_path):
    desc = descriptor({"name": "victim"}, {"name": "witness"})
    with Deployment(desc, recordings_dir=tmp_path) as dep:
        dep.start()
        dep.kill("victim")
        assert dep.wait(until=lambda: not dep.alive()["victim"], timeout_s=10) == "condition"
        # Its tokens go with its session; on a loaded machine that news can trail the process's exit a little.
        witnesses = ["fleet/a/alive/witness", "fleet/b/alive/witness"]
        assert dep.wait(until=lambda: dep.bus.alive_now("fleet/*/alive/*") == witnesses, timeout_s=10) == "condition"
        assert dep.crashed() == []
    assert dep.stop()["victim"] == -signal.SIGKILL
    assert dep.crashed() == []


def test_an_executable_process_starts_like_a_module_and_stops_cleanly(tmp_path):
    """`command` (any language): the launcher runs it with the service flags and waits for its token."""
    script = tmp_path / "their_service"
    script.write_text(f"#!/bin/sh\nexec {sys.executable} -m {DUMMY} \"$@\"\n")
    script.chmod(0o755)
    desc = decode_mapping({"vehicles": ["a"], "name": "t", "process": [
        {"name": "theirs", "command": [str(script)], "args": ["--service-name", "theirs"]}]}, Descriptor)
    with Deployment(desc, recordings_dir=tmp_path) as dep:
        dep.start()
        assert dep.bus.alive_now("fleet/*/alive/*") == ["fleet/a/alive/theirs"]
    assert dep.stop()["theirs"] == 0


def children_of(pid: int) -> set[int]:
    """Pids whose parent is `pid`, from /proc (Linux)."""
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue  # exited meanwhile
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(entry.name))
    return out


def running(pid: int) -> bool:
    """The process exists and is not a zombie (an orphan's exit may wait for a reaper)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def wait_for(condition, timeout_s: float, poll_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll_s)
    return True


def wait_for_started(tmp_path: Path, name: str) -> Path:
    """The log directory of the CLI launch once process `name` has logged `started`."""
    found: list[Path] = []

    def started() -> bool:
        found[:] = [p for p in (tmp_path / "rec").glob(f"desc-*/logs/{name}.log") if "started" in log_events(p)]
        return bool(found)

    assert wait_for(started, 30, 0.1), f"the launch never got to `{name}`"
    return found[0].parent


def write_descriptor(tmp_path: Path, *extra_args: str) -> Path:
    path = tmp_path / "desc.toml"
    path.write_text(
        'vehicles = ["a"]\n'
        f'[[process]]\nname = "one"\nmodule = "{DUMMY}"\nargs = ["--service-name", "one"]\n'
        f'[[process]]\nname = "two"\nmodule = "{DUMMY}"\nargs = {json.dumps(["--service-name", "two", *extra_args])}\n'
    )
    return path


def launch_cli(tmp_path: Path, *args: str, sigint_ignored: bool = False) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "deploy.cli", "launch", *args, "--recordings", str(tmp_path / "rec")],
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        # As a background job of a non-interactive shell starts it: SIGINT ignored from birth.
        preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if sigint_ignored else None,
    )


@pytest.mark.timeout(90)
def test_launch_command_exits_non_zero_and_names_the_crashed_child(tmp_path):
    proc = launch_cli(tmp_path, str(write_descriptor(tmp_path, "--crash-after-s", "0.5")), "--timeout", "20")
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1, out
    assert "two died early with exit code 3" in out
    assert "crashed" in out


@pytest.mark.timeout(90)
@pytest.mark.parametrize("sigint_ignored", [False, True], ids=["sigint_default", "sigint_inherited_ignored"])
def test_launch_command_stops_everything_on_ctrl_c_and_exits_zero(tmp_path, sigint_ignored):
    proc = launch_cli(tmp_path, str(write_descriptor(tmp_path)), sigint_ignored=sigint_ignored)
    logs = wait_for_started(tmp_path, "two")
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    for name in ("one", "two"):
        assert "stopping" in log_events(logs / f"{name}.log")
    assert "interrupted" in out


@pytest.mark.skipif(sys.platform != "linux", reason="the parent-death signal is Linux-only")
@pytest.mark.timeout(90)
def test_a_sigkilled_launcher_leaves_no_child_running(tmp_path):
    proc = launch_cli(tmp_path, str(write_descriptor(tmp_path)))
    try:
        logs = wait_for_started(tmp_path, "two")
        pids = children_of(proc.pid)
        assert len(pids) == 3, pids  # router, one, two
    finally:
        proc.kill()
        proc.communicate(timeout=10)
    assert wait_for(lambda: not any(running(p) for p in pids), timeout_s=lifeline.ORPHAN_GRACE_S + 1.5), \
        f"still running after the launcher's SIGKILL: {sorted(p for p in pids if running(p))}"
    for name in ("one", "two"):  # SIGTERM from the kernel: the ordinary orderly stop
        assert "stopping" in log_events(logs / f"{name}.log")


@pytest.mark.skipif(sys.platform != "linux", reason="the parent-death signal is Linux-only")
@pytest.mark.timeout(60)
def test_children_outlive_the_thread_that_started_them(tmp_path):
    desc = descriptor({"name": "one"})
    with Deployment(desc, recordings_dir=tmp_path) as dep:
        starter = threading.Thread(target=dep.start)
        starter.start()
        starter.join()
        assert dep.alive() == {"router": True, "one": True}
        # A parent-death signal tied to the ended thread would stop them within a cycle or two.
        assert dep.wait(timeout_s=1.5) == "timeout"
        assert dep.alive() == {"router": True, "one": True}
    assert dep.crashed() == []


@pytest.mark.skipif(sys.platform != "linux", reason="the parent-death signal is Linux-only")
@pytest.mark.timeout(60)
def test_a_child_whose_launcher_is_already_gone_exits_before_starting(tmp_path):
    log = tmp_path / "orphan.log"
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), STEERSTACK_PARENT_PID=str(os.getpid() + 1_000_000))
    with open(log, "wb") as out:
        rc = subprocess.run(
            [sys.executable, "-m", DUMMY, "--vehicle", "a", "--connect", "tcp/127.0.0.1:9"],
            cwd=REPO_ROOT, env=env, stdout=out, stderr=subprocess.STDOUT, timeout=30,
        ).returncode
    assert rc == 1
    events = log_events(log)
    assert "launcher_gone" in events and "started" not in events


def site(*processes: dict, edge_port: int = 0) -> Descriptor:
    """Dummy processes on an edge host and vehicle hosts `a` and `b`, each with its router."""
    procs = [{**p, "module": DUMMY, "args": ["--service-name", p["name"]]} for p in processes]
    hosts = [{"name": "edge", "role": "edge", "router": f"tcp/127.0.0.1:{edge_port}"},
             {"name": "a", "role": "vehicle", "router": "tcp/127.0.0.1:0"},
             {"name": "b", "role": "vehicle", "router": "tcp/127.0.0.1:0"}]
    return decode_mapping({"vehicles": ["a", "b"], "process": procs, "host": hosts, "name": "t",
                           "bus": {"mode": "client"}}, Descriptor)


@pytest.mark.timeout(90)
def test_a_site_runs_a_router_per_host_and_each_vehicle_process_once_per_vehicle(tmp_path):
    desc = site({"name": "planner", "host": "edge"}, {"name": "loop", "host": "vehicle"})
    with Deployment(desc, recordings_dir=tmp_path) as dep:
        dep.start()
        assert [c.name for c in dep.children] == ["router-edge", "router-a", "router-b", "planner", "loop@a",
                                                  "loop@b"]
        assert "--vehicle a" in " ".join(dep.child("loop@a").argv)
        # The launcher's session is on the edge router: the vehicles' tokens reach it over the links.
        assert {"fleet/a/alive/loop", "fleet/b/alive/loop"} <= dep.alive_tokens()
        dep.kill("router-edge")
        assert dep.restart("router-edge") > 0
        # The launcher's session and the vehicle routers link to the new edge router again.
        relinked = lambda: "fleet/b/alive/loop" in dep.bus.alive_now("fleet/*/alive/*", timeout_s=0.5)  # noqa: E731
        assert dep.wait(relinked, timeout_s=30) == "condition"
    assert dep.crashed() == []


@pytest.mark.timeout(60)
def test_a_vehicle_host_starts_alone_its_router_and_processes_while_the_edge_is_away(tmp_path):
    from deploy.launcher import free_port

    desc = site({"name": "planner", "host": "edge"}, {"name": "loop", "host": "vehicle"},
                edge_port=free_port("127.0.0.1"))
    with Deployment(desc, recordings_dir=tmp_path, host="vehicle:a") as dep:
        dep.start()  # no edge router anywhere: a vehicle starts in a partition too
        assert [c.name for c in dep.children] == ["router", "loop"]
        assert dep.alive_tokens() == {"fleet/a/alive/loop"}
    assert dep.crashed() == []
