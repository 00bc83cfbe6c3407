"""`steerstack mission` against `steerstack launch default`: the operator commands the whole stack.

The launcher prints the operator's endpoint; status, load and start go over it to the real mission
manager, which plans with the real global planner and runs the real local planner.
"""

from __future__ import annotations

import io
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from deploy import mission_cli

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = str(REPO_ROOT / "scenarios" / "warehouse_aisle.toml")
ENDPOINT = re.compile(r"--connect (\S+)")

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def launched(tmp_path_factory):
    rec = tmp_path_factory.mktemp("launch_default")
    proc = subprocess.Popen([sys.executable, "-m", "deploy.cli", "launch", "default", "--recordings", str(rec)],
                            cwd=REPO_ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    found = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "operator:" in line:
                found.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 240.0  # a fresh clone compiles the planner's kernels at the first start
        while not found.wait(0.5):
            assert proc.poll() is None, "".join(lines)
            assert time.monotonic() < deadline, "".join(lines)
        match = next(ENDPOINT.search(line) for line in lines if "operator:" in line)
        assert match, "".join(lines)
        yield match.group(1), rec
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        reader.join(timeout=10)
        proc.stdout.close()
    assert proc.returncode == 0, "".join(lines)


def cli(endpoint: str, *argv: str) -> tuple[int, str]:
    out = io.StringIO()
    code = mission_cli.main([*argv, "--connect", endpoint, "--timeout", "10"], out=out)
    return code, out.getvalue()


def status_until(endpoint: str, want: str, timeout_s: float = 60.0) -> str:
    deadline = time.monotonic() + timeout_s
    while True:
        code, text = cli(endpoint, "status")
        if code == 0 and want in text:
            return text
        assert time.monotonic() < deadline, f"status never showed {want!r}: {text}"
        time.sleep(0.5)


def test_status_load_start_and_abort_against_the_default_launch(launched):
    launched, rec = launched
    code, text = cli(launched, "status")
    assert code == 0 and text.startswith("amr1  IDLE"), text
    code, text = cli(launched, "load", SCENARIO, "--mission-id", "op1")
    assert code == 0 and "loaded mission op1: 1 tasks (route)" in text, text
    code, text = cli(launched, "start")
    assert code == 0 and "ok: planning" in text, text
    text = status_until(launched, "ACTIVE/EXECUTING/FORWARD")
    assert "mission op1" in text and "task 1/1 route" in text, text
    assert list(rec.glob("*/state/mission-amr1.json")), "the launch keeps the mission state in its run directory"
    code, text = cli(launched, "abort")
    assert code == 0 and "(now IDLE)" in text, text
