"""Builders for the recorder, readback, inspect and plot tests."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

KILLED_WRITER = textwrap.dedent(
    """
    import os, signal, sys
    from pathlib import Path
    from common import keys, schemas
    from common.schemas import GroundTruth, Header
    from services.recorder.core import Recorder, RecorderParams, RecordingInfo

    rec = Recorder(Path(sys.argv[1]), RecordingInfo(start_time_ns=1, software_version="kill", command_line="k"),
                   RecorderParams(chunk_size_bytes=16 * 1024))
    key = keys.GROUND_TRUTH.for_vehicle("v1")
    for i in range(int(sys.argv[2])):
        m = GroundTruth(header=Header(vehicle="v1", seq=i, stamp_ns=i), x=i * 0.01, y=0.0, psi=0.0, v=1.0,
                        delta=0.0, collision=False, min_clearance_m=2.0)
        rec.write(key, schemas.encode(m), log_ns=1_000 + i * 20_000_000)
    rec.flush()
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def killed_recording(path: Path, n: int) -> None:
    """Write `n` GroundTruth messages in 16 KiB chunks from a child process that then SIGKILLs itself."""
    proc = subprocess.run(
        [sys.executable, "-c", KILLED_WRITER, str(path), str(n)], cwd=REPO, capture_output=True, timeout=60
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()


def synthetic_run(path: Path, vehicles: tuple[str, ...] = ("v1",), scenario: str = "", duration_s: float = 6.0) -> None:
    """A small recorded run: a straight-then-arc global path, ground truth at 50 Hz slightly off it,
    planner status (completion score) and perceived obstacles at 10 Hz, one e-brake rising edge at 3 s."""
    import math

    from common import keys, schemas
    from common.schemas import (
        Completion,
        EmergencyBrake,
        GlobalPath,
        GroundTruth,
        Header,
        Obstacle,
        PerceivedObstacles,
        PlannerStatus,
    )
    from services.recorder.core import Recorder, RecordingInfo

    rec = Recorder(path, RecordingInfo(start_time_ns=0, software_version="test", command_line="t", scenario=scenario))
    for k, v in enumerate(vehicles):
        y0 = 3.0 * k
        n = 41
        px = [0.25 * i for i in range(n)]
        path_msg = GlobalPath(
            header=Header(vehicle=v, seq=0, stamp_ns=0), route_id="r", revision=0,
            x=px, y=[y0] * n, psi=[0.0] * n, v_max=[1.0] * n, kappa=[0.0] * n, direction=[1] * n, segment_id=[0] * n,
        )
        rec.write(keys.PATH.for_vehicle(v), schemas.encode(path_msg), log_ns=1)
        steps = int(duration_s * 50)
        for i in range(steps):
            t_ns = i * 20_000_000
            speed = 1.0 if i < 150 else max(0.0, 1.0 - (i - 150) * 0.02)
            gt = GroundTruth(
                header=Header(vehicle=v, seq=i, stamp_ns=t_ns), x=min(9.0, i * 0.02), y=y0 + 0.1 * math.sin(i / 20),
                psi=0.05 * math.cos(i / 20), v=speed, delta=0.1 * math.sin(i / 30), collision=False, min_clearance_m=1.0,
            )
            rec.write(keys.GROUND_TRUTH.for_vehicle(v), schemas.encode(gt), log_ns=t_ns)
            if i % 5 == 0:
                score = min(1.0, i / steps)
                done = score >= 0.5
                status = PlannerStatus(
                    header=Header(vehicle=v, seq=i // 5, stamp_ns=t_ns), cycle_time_ns=t_ns, active=True, reason="",
                    source="optimizer", stage_ns=[0] * 7, chosen=0, n_feasible=10,
                    completion=Completion(score, 0, 0, 0, 0, 0, 0, 0, False, done),
                )
                rec.write(keys.PLANNER_STATUS.for_vehicle(v), schemas.encode(status), log_ns=t_ns + 1)
                obs = PerceivedObstacles(
                    header=Header(vehicle=v, seq=i // 5, stamp_ns=t_ns),
                    obstacles=[Obstacle(id="p1", kind="pedestrian", x=6.0, y=y0 + 2.0 - i * 0.005, radius_m=0.3)],
                )
                rec.write(keys.OBSTACLES.for_vehicle(v), schemas.encode(obs), log_ns=t_ns + 2)
                brake = EmergencyBrake(header=Header(vehicle=v, seq=i // 5, stamp_ns=t_ns), active=i >= 150)
                rec.write(keys.EBRAKE.for_vehicle(v), schemas.encode(brake), log_ns=t_ns + 3)
    rec.finish()
