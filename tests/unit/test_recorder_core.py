"""Recorder core: what goes in comes back out, with schemas, times and counts."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest
from foxglove.messages import Grid, SceneUpdate
from mcap.reader import make_reader

from common import keys, schemas
from common.schemas import EmergencyBrake, GroundTruth, Header, SdfTile, VehicleState
from services.recorder.core import (
    COUNTS_METADATA,
    RECORDING_METADATA,
    Recorder,
    RecordingInfo,
    header_stamp_ns,
    schema_name_of,
)
from recording.readback import read_messages
from services.recorder.viz import FootprintBox, Visualizer
from tests.recorder_helpers import decode_protobuf, decode_viz, validate_recording

REPO = Path(__file__).resolve().parents[2]

INFO = RecordingInfo(start_time_ns=123, software_version="0.1.0+test", command_line="recorder --out x", scenario="s1")
STATE_KEY = keys.STATE.for_vehicle("v1")
EBRAKE_KEY = keys.EBRAKE.for_vehicle("v1")


def _state(seq: int, stamp_ns: int) -> VehicleState:
    return VehicleState(header=Header(vehicle="v1", seq=seq, stamp_ns=stamp_ns), x=seq * 0.5, y=-1.0, psi=0.1, v=1.5, delta=0.02)


def _write_two_topics(path) -> tuple[list[VehicleState], list[EmergencyBrake]]:
    rec = Recorder(path, INFO)
    states = [_state(i, 1_000 + i) for i in range(5)]
    brakes = [EmergencyBrake(header=Header(vehicle="v1", seq=i, stamp_ns=2_000 + i), active=i == 1) for i in range(3)]
    for i, m in enumerate(states):
        rec.write(STATE_KEY, schemas.encode(m), log_ns=10_000 + i * 20)
    for i, m in enumerate(brakes):
        rec.write(EBRAKE_KEY, schemas.encode(m), log_ns=10_005 + i * 20)
    rec.finish()
    return states, brakes


def test_messages_written_come_back_equal(tmp_path):
    path = tmp_path / "run.mcap"
    states, brakes = _write_two_topics(path)
    back = list(read_messages(path))
    assert [r.message for r in back if r.key == STATE_KEY] == states
    assert [r.message for r in back if r.key == EBRAKE_KEY] == brakes
    assert {r.schema_name for r in back} == {"VehicleState", "EmergencyBrake"}
    # log-time order across channels: 10000, 10005, 10020, 10025, ...
    assert [r.log_time_ns for r in back] == sorted(r.log_time_ns for r in back)


def test_counts_per_key_in_object_and_metadata(tmp_path):
    path = tmp_path / "run.mcap"
    rec = Recorder(path, INFO)
    for i in range(7):
        rec.write(STATE_KEY, schemas.encode(_state(i, i)), log_ns=i)
    rec.write(EBRAKE_KEY, schemas.encode(EmergencyBrake(header=Header(vehicle="v1", seq=0, stamp_ns=0), active=True)), 9)
    assert rec.finish() == {STATE_KEY: 7, EBRAKE_KEY: 1}
    with path.open("rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        stats = reader.get_summary().statistics
    assert meta[COUNTS_METADATA] == {STATE_KEY: "7", EBRAKE_KEY: "1"}
    assert meta[RECORDING_METADATA] == {
        "start_time_ns": "123",
        "software_version": "0.1.0+test",
        "command_line": "recorder --out x",
        "scenario": "s1",
        "descriptor": "",
        "recording_path": str(path),  # filled in by the recorder when not given
        "scenario_path": "",
        "git_describe": "",
        "segment": "0",
    }
    assert stats.message_count == 8


def test_one_channel_per_key_with_inline_json_schema(tmp_path):
    path = tmp_path / "run.mcap"
    _write_two_topics(path)
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    assert set(channels) == {STATE_KEY, EBRAKE_KEY}
    for topic, name in ((STATE_KEY, "VehicleState"), (EBRAKE_KEY, "EmergencyBrake")):
        ch = channels[topic]
        assert ch.message_encoding == "json"
        schema = summary.schemas[ch.schema_id]
        assert (schema.name, schema.encoding) == (name, "jsonschema")
        doc = json.loads(schema.data)
        # Root object inline (Foxglove does not follow a root $ref).
        assert "$ref" not in doc and doc["type"] == "object" and doc["title"] == name
        assert "header" in doc["properties"]


def test_unknown_key_is_recorded_schemaless_and_liveliness_with_its_own_schema(tmp_path):
    path = tmp_path / "run.mcap"
    rec = Recorder(path, INFO)
    rec.write("fleet/v1/alive/threat", b'{"alive":true}', log_ns=5)
    rec.write("somewhere/else", b"\x00raw", log_ns=6)
    rec.finish()
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    assert sorted(channels) == ["fleet/v1/alive/threat", "somewhere/else"]
    assert channels["somewhere/else"].schema_id == 0
    alive = summary.schemas[channels["fleet/v1/alive/threat"].schema_id]
    assert (alive.name, alive.encoding) == ("AliveChange", "jsonschema")
    assert [(r.key, r.schema_name, r.message) for r in read_messages(path)] == [
        ("fleet/v1/alive/threat", "AliveChange", b'{"alive":true}'),
        ("somewhere/else", "", b"\x00raw"),
    ]


def test_publish_time_is_the_header_stamp_else_log_time(tmp_path):
    path = tmp_path / "run.mcap"
    rec = Recorder(path, INFO)
    rec.write(STATE_KEY, schemas.encode(_state(0, 777)), log_ns=1_000)
    rec.write("fleet/v1/x/y", b'{"no_header": 1}', log_ns=2_000)
    rec.write("fleet/v1/x/z", b"not json", log_ns=3_000)
    rec.write("fleet/v1/x/w", b"not json", log_ns=4_000, publish_ns=3_500)
    rec.finish()
    times = {r.key: (r.log_time_ns, r.publish_time_ns) for r in read_messages(path)}
    assert times == {
        STATE_KEY: (1_000, 777),
        "fleet/v1/x/y": (2_000, 2_000),
        "fleet/v1/x/z": (3_000, 3_000),
        "fleet/v1/x/w": (4_000, 3_500),
    }


def test_header_stamp_parse_is_tolerant():
    gt = GroundTruth(
        header=Header(vehicle="a", seq=3, stamp_ns=42), x=0, y=0, psi=0, v=0, delta=0, collision=False, min_clearance_m=1
    )
    assert header_stamp_ns(schemas.encode(gt)) == 42
    assert header_stamp_ns(b'{"header": {"stamp_ns": "x"}}') is None
    assert header_stamp_ns(b"[1, 2]") is None
    assert header_stamp_ns(b"\xff") is None


def test_schema_names_come_from_the_key_table():
    assert schema_name_of(keys.SDF.for_vehicle("v2")) == "SdfTile"
    assert schema_name_of(keys.PLAN.for_vehicle("v2")) is None  # a query has two schemas
    assert schema_name_of("fleet/v2/alive/threat") == "AliveChange"
    assert schema_name_of("fleet/v2/nobody/nothing") is None


def test_never_overwrites_and_refuses_writes_after_finish(tmp_path):
    path = tmp_path / "run.mcap"
    rec = Recorder(path, INFO)
    with pytest.raises(FileExistsError):
        Recorder(path, INFO)
    rec.finish()
    assert rec.finish() == {}  # idempotent
    with pytest.raises(RuntimeError):
        rec.write(STATE_KEY, b"{}", log_ns=1)


def test_recording_info_metadata_is_all_strings():
    assert all(isinstance(v, str) for v in INFO.as_metadata().values())
    assert set(INFO.as_metadata()) == set(msgspec.structs.asdict(INFO)) | {"segment"}
    assert INFO.as_metadata(3)["segment"] == "3"


def _viz_recording(path):
    rec = Recorder(path, INFO, visualizer=Visualizer(FootprintBox(2.0, 1.0, 0.5)))
    for i in range(50):  # 1 s of 50 Hz state and 10 Hz 4x4 tiles
        t = i * 20_000_000
        rec.write(STATE_KEY, schemas.encode(_state(i, t)), log_ns=t)
        if i % 5 == 0:
            tile = SdfTile(Header("v1", i // 5, t), 1.0, 2.0, 0.5, 4, 4, bytes(64))
            rec.write(keys.SDF.for_vehicle("v1"), schemas.encode(tile), log_ns=t + 1)
    rec.finish()
    return rec


def test_viz_channels_carry_the_foxglove_sdks_schemas_and_encoding(tmp_path):
    path = tmp_path / "viz.mcap"
    rec = _viz_recording(path)
    assert rec.counts == {STATE_KEY: 50, keys.SDF.for_vehicle("v1"): 10}  # raw only
    assert rec.viz_counts == {"viz/v1/scene": 10, "viz/v1/sdf": 10}
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        channels = {c.topic: c for c in summary.channels.values()}
        for topic, sdk_type in (("viz/v1/scene", SceneUpdate), ("viz/v1/sdf", Grid)):
            ch = channels[topic]
            schema = summary.schemas[ch.schema_id]
            sdk = sdk_type.get_schema()
            assert (schema.name, schema.encoding, schema.data) == (sdk.name, "protobuf", sdk.data)
            assert ch.message_encoding == "protobuf"
            messages = [decode_protobuf(schema.name, schema.data, m.data) for _, _, m in reader.iter_messages([topic])]
            assert len(messages) == 10
        grid = messages[-1]
        assert (grid.column_count, grid.frame_id, len(grid.data)) == (4, "map", 64)
    assert meta[COUNTS_METADATA] == {STATE_KEY: "50", keys.SDF.for_vehicle("v1"): "10"}
    assert meta["recorder_viz_counts"] == {"viz/v1/scene": "10", "viz/v1/sdf": "10"}
    result = validate_recording(path)
    assert result.failures == [] and (result.jsonschema, result.protobuf) == (60, 20)


def test_run_parameters_are_the_scenarios_and_need_no_planner_code():
    from common.scenario import load_scenario
    from services.recorder.service import git_describe, run_parameters, software_version

    sc = load_scenario("warehouse_aisle")
    params = run_parameters(sc)
    assert set(params) == {"vehicle_profile", "mission_context"}
    profile = json.loads(params["vehicle_profile"])
    assert profile["name"] == sc.vehicle_profile().name and profile["wheelbase_m"] > 0
    assert params["mission_context"] == sc.mission.context
    assert software_version() == "0.1.0"
    assert isinstance(git_describe(), str)  # "" outside a checkout, never an error


def test_a_fleet_scenarios_parameters_and_footprints_are_each_vehicles():
    from common.scenario import load_scenario
    from services.recorder.service import footprints, run_parameters

    sc = load_scenario("fleet_yard")
    vehicles = sc.vehicle_ids()
    params = run_parameters(sc)
    assert set(params) == {"vehicle_profiles", "mission_contexts"}
    profiles, contexts = json.loads(params["vehicle_profiles"]), json.loads(params["mission_contexts"])
    assert list(profiles) == list(contexts) == vehicles
    for v in vehicles:
        view = sc.for_vehicle(v)
        assert profiles[v]["name"] == view.vehicle_profile().name and contexts[v] == view.mission.context
    assert len({p["name"] for p in profiles.values()}) == 2  # a tractor and a utility truck
    default, by_vehicle = footprints(sc)
    assert list(by_vehicle) == vehicles and default == by_vehicle[vehicles[0]]
    assert by_vehicle[vehicles[0]] != by_vehicle[vehicles[1]]
    # the viz draws each vehicle with its own until its PlannerConfig names one, the default for any other
    box_a, box_b = FootprintBox(3.0, 1.5, 0.5), FootprintBox(5.0, 2.0, 1.0)
    visualizer = Visualizer(box_a, footprints={"b": box_b})
    state = lambda v: VehicleState(Header(v, 0, 0), 0.0, 0.0, 0.0, 0.0, 0.0)  # noqa: E731
    for v, box in (("a", box_a), ("b", box_b), ("c", box_a)):
        (msg,) = visualizer.observe(keys.STATE.for_vehicle(v), schemas.encode(state(v)), 0)
        cube = next(e for e in decode_viz(msg.message).entities if e.id == "footprint").cubes[0]
        assert (cube.size.x, cube.size.y) == pytest.approx((box.length_m, box.width_m))


def test_the_recorder_imports_no_planner_or_threat_code():
    code = "import sys, services.recorder.service; print(sorted(m for m in sys.modules if m.startswith('services.')))"
    done = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=60)
    loaded = done.stdout.strip()
    assert done.returncode == 0, done.stderr
    assert "services.recorder.service" in loaded
    assert "local_planner" not in loaded and "services.threat" not in loaded, loaded
