"""Builders and checks for the recorder, readback, inspect, view and plot tests."""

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


# --- JSON Schema checks ------------------------------------------------------------------------------------


def validation_errors(instance, schema: dict) -> list[str]:
    """Where `instance` breaks `schema` (a real JSON Schema validator, the dialect the schema declares or the
    latest); [] when it validates."""
    import jsonschema

    validator = jsonschema.validators.validator_for(schema)(schema)
    return [f"{'/'.join(map(str, e.absolute_path)) or '$'}: {e.message}" for e in validator.iter_errors(instance)]


def inline_form_problems(schema: dict, where: str = "$") -> list[str]:
    """What breaks the inline form the recorder promises for its JSON Schemas (services/recorder/README.md):
    objects with `properties` (a dict's may be empty); no `$ref`; every field one `type` (a nullable one: that type and "null"),
    or a oneOf of numeric constants; base64 only on a string field; arrays of boolean / plain string / number /
    integer / object. Apart from the nullable `type` list this is what Foxglove's JSON Schema reader takes."""
    if schema.get("type") not in ("object", ["object", "null"]) or "properties" not in schema:
        return [f"{where}: not an object schema with properties"]
    problems = []
    for name, field in schema.get("properties", {}).items():
        at = f"{where}.{name}"
        if "$ref" in field:
            problems.append(f"{at}: $ref")
            continue
        if isinstance(field.get("oneOf"), list):
            if not all(isinstance(alt.get("const"), (int, float)) for alt in field["oneOf"]):
                problems.append(f"{at}: oneOf alternatives must be numeric constants")
            continue
        kind = field.get("type")
        if isinstance(kind, list) and len(kind) == 2 and kind[1] == "null":
            kind = kind[0]
        if kind in ("boolean", "number", "integer"):
            continue
        if kind == "string":
            if field.get("contentEncoding") not in (None, "base64"):
                problems.append(f"{at}: contentEncoding {field['contentEncoding']!r}")
        elif kind == "object":
            problems += inline_form_problems(field, at)
        elif kind == "array":
            items = field.get("items", {})
            item_kind = items.get("type")
            if item_kind == "object":
                problems += inline_form_problems(items, f"{at}[]")
            elif item_kind not in ("boolean", "string", "number", "integer") or (
                item_kind == "string" and "contentEncoding" in items
            ):
                problems.append(f"{at}: array items of type {item_kind!r}")
        else:
            problems.append(f"{at}: type {kind!r} ({sorted(field)})")
    return problems


def message_samples() -> list:
    """One sample of every type in common.schemas.MESSAGE_TYPES with every optional field null, and one with
    them all set (types without optional fields: once)."""
    import numpy as np

    from common.schemas import (
        Blockage,
        CandidateCosts,
        Completion,
        EmergencyBrake,
        GlobalPath,
        GroundTruth,
        Header,
        InputRefs,
        MissionReply,
        MissionRequest,
        MissionState,
        Obstacle,
        PerceivedObstacles,
        PlanReply,
        PlannerCommand,
        PlannerConfig,
        MissionTask,
        PlannerStatus,
        PlanRequest,
        Pose2D,
        SdfTile,
        ThreatAssessment,
        ThreatConfig,
        Trajectory,
        VehicleState,
    )

    h = Header(vehicle="v1", seq=3, stamp_ns=1_000)
    path = GlobalPath(h, "r", 1, [0.0, 0.25], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0], [0.0, 0.0], [1, 1], [0, 0])
    costs = CandidateCosts(goal=[0.1, 0.2], heading=[0.0, 0.3], path=[0.2, 0.1], obs=[0.0, 1.0], total=[0.3, -1.0],
                           feasible=[True, False], steer_rate=[0.0, 0.1])
    completion = Completion(0.5, 0.1, 0.0, 0.2, 0.3, 0.0, 0.0, 0.4, False, False)
    status = dict(header=h, cycle_time_ns=5, active=True, reason="", source="optimizer", stage_ns=[1] * 7, chosen=0,
                  n_feasible=1)
    return [
        VehicleState(h, 1.0, 2.0, 0.1, 0.5, 0.01),
        PerceivedObstacles(h, [Obstacle("p1", "pedestrian", 3.0, 4.0, 0.3, vx=0.5)], sensor_range_m=20.0),
        GroundTruth(h, 1.0, 2.0, 0.1, 0.5, 0.01, False, 1.5, distance_travelled_m=3.0, sim_time_s=2.0),
        path,
        PlanRequest("v1", "r", Pose2D(0.0, 0.0), [Pose2D(5.0, 0.0)]),
        PlanRequest("v1", "r", Pose2D(0.0, 0.0, psi=0.0), [Pose2D(5.0, 0.0, psi=1.0)], directions=[1],
                    v_max_mps=1.5),
        PlanReply(ok=False, reason="no route"),
        PlanReply(ok=True, path=path),
        SdfTile(h, 1.0, 2.0, 0.5, 2, 3, np.arange(6, dtype=np.float32).tobytes(), state_seq=3),
        SdfTile(h, 1.0, 2.0, 0.5, 2, 3, np.arange(12, dtype=np.float32).tobytes(), frames=2, frame_step_s=0.5),
        ThreatAssessment(h, severity=0.0, danger=False),
        ThreatAssessment(h, severity=0.7, danger=True, forward_distance_m=4.5, emergency=True, obstacle_id="p1",
                         direction=1),
        EmergencyBrake(h, active=False),
        EmergencyBrake(h, active=True, reason="pedestrian", forward_distance_m=1.2),
        PlannerCommand(h, active=True, route_id="r"),
        MissionRequest(action="start", waypoints=[Pose2D(1.0, 2.0), Pose2D(3.0, 4.0, psi=0.5)], directions=[1, -1]),
        MissionRequest(action="start", mission_id="m", context="precision_arrival", tasks=[
            MissionTask(kind="goto", waypoints=[Pose2D(5.0, 0.0, psi=0.0)]),
            MissionTask(kind="wait", duration_s=3.0),
            MissionTask(kind="cover", waypoints=[Pose2D(0.0, 0.0), Pose2D(9.0, 0.0), Pose2D(9.0, 9.0)],
                        implement_width_m=3.0, headland_m=6.0, name="field")]),
        MissionReply(ok=True, state="ACTIVE"),
        MissionState(h, state="ACTIVE", substate="EXECUTING/REVERSING", progress=0.4, task_index=1, task_count=3,
                     task_kind="park", transition="reversing", hold="no_feasible_trajectory"),
        Trajectory(h, 5, [0.0, 0.1], [0.0, 0.0], [0.0, 0.0], [0.5, 0.5], [0.0, 0.0], [0.1, 0.2], "optimizer",
                   inputs=InputRefs(state_seq=3, unavailable="stale_sdf")),
        ThreatConfig(h, implementation="baseline", version="1", params={"corridor_margin_m": 0.3, "tile": None,
                                                                         "model": {}}),
        ThreatConfig(h, implementation="predictive", version="1", params={"rate_hz": 10.0},
                     model_params={"frames": 6, "model_file": "models/threat-motion.npz"}, model_sha256="ab" * 32,
                     vehicle_profile={"name": "amr", "wheelbase_m": 0.6}),
        PlannerStatus(**status),
        PlannerStatus(**status, candidates=costs, completion=completion, zone="aisle", direction=-1,
                      blockage=Blockage(distance_m=2.5, x=7.4, y=0.0, radius_m=0.45)),
        PlannerConfig(h, vehicle_profile={"name": "amr", "wheelbase_m": 0.6, "n_axles": 2}, default_context="c",
                      optimizer_overrides={"n_candidates": 64, "w_goal": 0.5}),
    ]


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


def decode_protobuf(schema_name: str, schema_data: bytes, payload: bytes):
    """A protobuf payload decoded with the FileDescriptorSet of its schema record, as a reader like Foxglove
    does it (the message type is the schema's name)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    for f in descriptor_pb2.FileDescriptorSet.FromString(schema_data).file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name)).FromString(payload)


def decode_viz(message):
    """A Foxglove SDK message, encoded by the SDK and decoded again with the SDK's own schema."""
    schema = type(message).get_schema()
    return decode_protobuf(schema.name, schema.data, message.encode())


class Validated:
    """What `validate_recording` found: messages checked per schema encoding, and every failure."""

    def __init__(self) -> None:
        self.jsonschema = 0  # raw messages validated against their channel's JSON Schema
        self.protobuf = 0  # viz messages decoded with their channel's protobuf schema
        self.schemaless: set[str] = set()  # topics recorded without a schema
        self.failures: list[str] = []


def validate_recording(paths) -> Validated:
    """Check every message of a recording (one file or several) against its own channel's schema."""
    import json

    import jsonschema

    from recording.readback import open_records

    out = Validated()
    validators: dict[bytes, object] = {}
    for path in [paths] if isinstance(paths, (str, Path)) else paths:
        for schema, channel, message in open_records(path):
            if schema is None:
                out.schemaless.add(channel.topic)
            elif schema.encoding == "jsonschema":
                validator = validators.get(schema.data)
                if validator is None:
                    doc = json.loads(schema.data)
                    validator = validators[schema.data] = jsonschema.validators.validator_for(doc)(doc)
                out.jsonschema += 1
                for e in validator.iter_errors(json.loads(message.data)):
                    where = "/".join(map(str, e.absolute_path)) or "$"
                    out.failures.append(f"{channel.topic} ({schema.name}) {where}: {e.message}")
            elif schema.encoding == "protobuf":
                out.protobuf += 1
                try:
                    decode_protobuf(schema.name, schema.data, message.data)
                except Exception as exc:  # DecodeError, or a schema that does not load
                    out.failures.append(f"{channel.topic} ({schema.name}): {type(exc).__name__}: {exc}")
            else:
                out.failures.append(f"{channel.topic}: schema encoding {schema.encoding!r}")
    return out
