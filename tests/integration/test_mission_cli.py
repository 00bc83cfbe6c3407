"""`steerstack mission` against a live mission manager process (the test's session plays its peers)."""

from __future__ import annotations

import io
import threading
import time

import pytest

from deploy import mission_cli
from tests.contract.test_mission_manager_contract import V, FakePeers, start_service, wait_alive
from tests.service_process import free_port, stop_service

pytestmark = pytest.mark.timeout(120)

SCENARIO = "scenarios/warehouse_aisle.toml"


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    port = free_port()
    peers = FakePeers(port)
    log_path = tmp_path_factory.mktemp("mission_cli") / "stderr.jsonl"
    proc = start_service(port, log_path)
    try:
        wait_alive(peers, proc, log_path)
        yield peers, f"tcp/127.0.0.1:{port}"
    finally:
        try:
            stop_service(proc, log_path)
        finally:
            peers.close()


def cli(endpoint: str, *argv: str) -> tuple[int, str]:
    out = io.StringIO()
    code = mission_cli.main([*argv, "--connect", endpoint], out=out)
    return code, out.getvalue()


def test_load_start_pause_resume_abort_and_status(live):
    peers, ep = live
    code, text = cli(ep, "load", SCENARIO)  # the vehicle is found: the only mission manager alive
    assert code == 0 and text.startswith(f"{V}  ok: loaded mission warehouse_aisle"), text
    code, text = cli(ep, "start")
    assert code == 0 and "ok: planning" in text, text
    peers.states.wait_for(lambda m: m.substate.startswith("EXECUTING"))
    code, text = cli(ep, "status")
    assert code == 0 and text.startswith(f"{V}  ACTIVE/EXECUTING/FORWARD") and "mission warehouse_aisle" in text, text
    assert "task 1/1 route" in text and "last: planned: route" in text, text
    assert cli(ep, "pause")[0] == 0
    peers.states.wait_for(lambda m: m.state == "PAUSED")
    code, text = cli(ep, "resume", "--vehicle", V)
    assert code == 0 and "resumed" in text, text
    code, text = cli(ep, "abort")
    assert code == 0 and "aborted" in text and "(now IDLE)" in text, text


def test_a_refused_command_prints_the_reason_and_exits_1(live):
    _, ep = live
    cli(ep, "abort")
    code, text = cli(ep, "resume")
    assert code == 1 and "refused: cannot resume in IDLE" in text, text


def test_watch_prints_the_state_as_it_changes(live):
    _, ep = live
    cli(ep, "abort")
    out, result = io.StringIO(), []
    t = threading.Thread(daemon=True, target=lambda: result.append(
        mission_cli.main(["watch", "--count", "3", "--connect", ep], out=out)))
    t.start()
    deadline = time.monotonic() + 20.0
    while "IDLE" not in out.getvalue():  # the current state first (heartbeat at 2 Hz)
        assert time.monotonic() < deadline, out.getvalue()
        time.sleep(0.05)
    cli(ep, "start", SCENARIO, "--mission-id", "w1")
    t.join(timeout=30.0)
    lines = out.getvalue().strip().splitlines()
    assert result == [0] and len(lines) == 3, lines
    assert "IDLE" in lines[0] and "ACTIVE/PLANNING  mission w1" in lines[1], lines
    assert "ACTIVE/EXECUTING/FORWARD" in lines[2], lines
    cli(ep, "abort")


def test_bad_use_is_a_clear_error(live, capsys, tmp_path):
    _, ep = live
    assert cli(ep, "load")[0] == 2
    assert "needs FILE" in capsys.readouterr().err
    bad = tmp_path / "m.toml"
    bad.write_text("[mission]\nwaypoints = []\n")
    assert cli(ep, "load", str(bad))[0] == 2
    assert "must not be empty" in capsys.readouterr().err
    assert cli(ep, "status", "--vehicle", "nobody", "--timeout", "1")[0] == 2
    assert "no reply" in capsys.readouterr().err
