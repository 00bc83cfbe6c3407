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


# --- JSON Schema checks (jsonschema is not a dependency; these cover the keywords the recorder emits) ---

_JSON_TYPES = {
    "object": dict,
    "array": list,
    "string": str,
    "boolean": bool,
}


def schema_errors(instance, schema: dict, where: str = "$") -> list[str]:
    """Where `instance` breaks `schema` (type, properties, required, items, minimum, maximum, enum,
    oneOf of constants, base64 contentEncoding); [] when it validates."""
    import base64
    import binascii

    errors: list[str] = []
    kind = schema.get("type")
    if kind == "number":
        ok = isinstance(instance, (int, float)) and not isinstance(instance, bool)
    elif kind == "integer":
        ok = isinstance(instance, int) and not isinstance(instance, bool)
    elif kind is not None:
        ok = isinstance(instance, _JSON_TYPES[kind])
    else:
        ok = True
    if not ok:
        return [f"{where}: {instance!r} is not of type {kind}"]
    if "minimum" in schema and instance < schema["minimum"]:
        errors.append(f"{where}: {instance} < minimum {schema['minimum']}")
    if "maximum" in schema and instance > schema["maximum"]:
        errors.append(f"{where}: {instance} > maximum {schema['maximum']}")
    if "enum" in schema and instance not in schema["enum"]:
        errors.append(f"{where}: {instance!r} not in {schema['enum']}")
    if "oneOf" in schema and sum(1 for alt in schema["oneOf"] if alt.get("const") == instance) != 1:
        errors.append(f"{where}: {instance!r} matches no oneOf constant")
    if schema.get("contentEncoding") == "base64":
        try:
            base64.b64decode(instance, validate=True)
        except (binascii.Error, ValueError):
            errors.append(f"{where}: not base64")
    if kind == "object":
        for name in schema.get("required", []):
            if name not in instance:
                errors.append(f"{where}: required field {name!r} missing")
        for name, value in instance.items():
            sub = schema.get("properties", {}).get(name)
            if sub is not None:
                errors += schema_errors(value, sub, f"{where}.{name}")
    if kind == "array" and "items" in schema:
        for i, item in enumerate(instance):
            errors += schema_errors(item, schema["items"], f"{where}[{i}]")
    return errors


def foxglove_reader_problems(schema: dict, where: str = "$") -> list[str]:
    """What Foxglove's JSON Schema reader (mcap-support parseJsonSchema) would refuse: it takes objects with
    `properties`, one `type` per field (or a oneOf of numeric constants), base64 only on plain string
    fields, and arrays of boolean / plain string / number / integer / object; no `$ref`."""
    if schema.get("type") != "object":
        return [f"{where}: not an object schema"]
    problems = []
    for name, field in schema.get("properties", {}).items():
        at = f"{where}.{name}"
        if isinstance(field.get("oneOf"), list):
            if not all(isinstance(alt.get("const"), (int, float)) for alt in field["oneOf"]):
                problems.append(f"{at}: oneOf alternatives must be numeric constants")
            continue
        kind = field.get("type")
        if kind in ("boolean", "number", "integer"):
            continue
        if kind == "string":
            if field.get("contentEncoding") not in (None, "base64"):
                problems.append(f"{at}: contentEncoding {field['contentEncoding']!r}")
        elif kind == "object":
            problems += foxglove_reader_problems(field, at)
        elif kind == "array":
            items = field.get("items", {})
            item_kind = items.get("type")
            if item_kind == "object":
                problems += foxglove_reader_problems(items, f"{at}[]")
            elif item_kind not in ("boolean", "string", "number", "integer") or (
                item_kind == "string" and "contentEncoding" in items
            ):
                problems.append(f"{at}: array items of type {item_kind!r}")
        else:
            problems.append(f"{at}: type {kind!r} ({sorted(field)})")
    return problems


def old_schema_run(path: Path) -> None:
    """A recording from an earlier schema version: headers with schema_version 0, and messages without the
    fields added since (GroundTruth without distance_travelled_m / sim_time_s, PlannerStatus without
    route_id and the later diagnostics), written as raw JSON the way the old stack put them on the wire."""
    import json

    from common import keys
    from services.recorder.core import Recorder, RecordingInfo

    rec = Recorder(path, RecordingInfo(start_time_ns=0, software_version="0.0.1", command_line="old"))
    for i in range(100):  # 2 s of ground truth at 50 Hz
        t_ns = i * 20_000_000
        header = {"vehicle": "v1", "seq": i, "stamp_ns": t_ns, "schema_version": 0}
        gt = {"header": header, "x": i * 0.02, "y": 0.0, "psi": 0.0, "v": 1.0, "delta": 0.0, "collision": False,
              "min_clearance_m": 1.5}
        rec.write(keys.GROUND_TRUTH.for_vehicle("v1"), json.dumps(gt).encode(), log_ns=t_ns)
        if i % 5 == 0:
            status = {"header": {**header, "seq": i // 5}, "cycle_time_ns": t_ns, "active": True, "reason": "",
                      "source": "optimizer", "stage_ns": [0] * 7, "chosen": 0, "n_feasible": 3,
                      "completion": {"score": i / 100, "rule_stopped_near": 0, "rule_passed_goal": 0,
                                     "rule_very_near": 0, "near_goal": 0, "very_near_goal": 0, "stopped": 0,
                                     "high_progress": 0, "passed_goal": False, "completed": False}}
            rec.write(keys.PLANNER_STATUS.for_vehicle("v1"), json.dumps(status).encode(), log_ns=t_ns + 1)
    rec.finish()
