"""Foxglove viz topics: schemas as Foxglove defines and reads them, hand-checked geometry, the rate limit."""

from __future__ import annotations

import base64
import json
import math

import msgspec
import numpy as np
import pytest

from common import keys, schemas
from common.schemas import GlobalPath, GroundTruth, Header, Obstacle, PerceivedObstacles, SdfTile, Trajectory, VehicleState
from services.recorder import foxglove
from services.recorder.foxglove import FootprintBox, Grid, SceneUpdate, Visualizer, footprint_cube, footprint_outline
from tests.recorder_helpers import foxglove_reader_problems, schema_errors

# Property names of Foxglove's JSON schemas (github.com/foxglove/schemas, schemas/jsonschema/*.json).
POSE = {"position", "orientation"}
FOXGLOVE_FIELDS = {
    "SceneUpdate": {"deletions", "entities"},
    "SceneEntity": {"timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows", "cubes",
                    "spheres", "cylinders", "lines", "triangles", "texts", "models"},
    "SceneEntityDeletion": {"timestamp", "type", "id"},
    "CubePrimitive": {"pose", "size", "color"},
    "SpherePrimitive": {"pose", "size", "color"},
    "CylinderPrimitive": {"pose", "size", "bottom_scale", "top_scale", "color"},
    "LinePrimitive": {"type", "pose", "thickness", "scale_invariant", "points", "color", "colors", "indices"},
    "Grid": {"timestamp", "frame_id", "pose", "column_count", "cell_size", "row_stride", "cell_stride", "fields",
             "data"},
    "PackedElementField": {"name", "offset", "type"},
}

SCENE = foxglove.json_schema(SceneUpdate, "foxglove.SceneUpdate", namespace="foxglove.")
GRID = foxglove.json_schema(Grid, "foxglove.Grid", namespace="foxglove.")
ENTITY = SCENE["properties"]["entities"]["items"]
BOX = FootprintBox(length_m=2.0, width_m=1.0, rear_overhang_m=0.5)
V = "v1"


def _h(seq: int = 0) -> Header:
    return Header(vehicle=V, seq=seq, stamp_ns=seq)


def _tile(rows: int, cols: int, values, cx: float = 10.0, cy: float = 20.0, r: float = 0.5) -> SdfTile:
    data = np.asarray(values, dtype=np.float32).reshape(rows, cols).tobytes()
    return SdfTile(_h(), center_x=cx, center_y=cy, resolution_m=r, rows=rows, cols=cols, data=data)


def test_schemas_carry_foxglove_names_and_fields():
    assert SCENE["title"] == "foxglove.SceneUpdate" and GRID["title"] == "foxglove.Grid"
    assert set(SCENE["properties"]) == FOXGLOVE_FIELDS["SceneUpdate"]
    assert set(ENTITY["properties"]) == FOXGLOVE_FIELDS["SceneEntity"]
    assert ENTITY["title"] == "foxglove.SceneEntity"
    assert set(SCENE["properties"]["deletions"]["items"]["properties"]) == FOXGLOVE_FIELDS["SceneEntityDeletion"]
    for field, name in (("cubes", "CubePrimitive"), ("spheres", "SpherePrimitive"),
                        ("cylinders", "CylinderPrimitive"), ("lines", "LinePrimitive")):
        item = ENTITY["properties"][field]["items"]
        assert item["title"] == f"foxglove.{name}" and set(item["properties"]) == FOXGLOVE_FIELDS[name]
        assert set(item["properties"]["pose"]["properties"]) == POSE
    assert set(GRID["properties"]) == FOXGLOVE_FIELDS["Grid"]
    assert set(GRID["properties"]["fields"]["items"]["properties"]) == FOXGLOVE_FIELDS["PackedElementField"]
    assert GRID["properties"]["data"] == {"type": "string", "contentEncoding": "base64"}
    assert ENTITY["properties"]["timestamp"]["title"] == "time"
    assert ENTITY["properties"]["lifetime"]["title"] == "duration"
    line_type = ENTITY["properties"]["lines"]["items"]["properties"]["type"]
    assert [(c["title"], c["const"]) for c in line_type["oneOf"]] == [("LINE_STRIP", 0), ("LINE_LOOP", 1),
                                                                      ("LINE_LIST", 2)]
    float32 = [c for c in GRID["properties"]["fields"]["items"]["properties"]["type"]["oneOf"] if c["const"] == 7]
    assert float32 == [{"title": "FLOAT32", "const": 7}]


@pytest.mark.parametrize("name", ["foxglove.SceneUpdate", "foxglove.Grid", *schemas.MESSAGE_TYPES])
def test_every_recorded_schema_is_one_foxglove_can_read(name):
    type_ = foxglove.VIZ_TYPES.get(name) or schemas.MESSAGE_TYPES[name]
    doc = foxglove.json_schema(type_, name)
    assert "$ref" not in json.dumps(doc) and "$defs" not in doc
    assert foxglove_reader_problems(doc) == []


def test_nullable_and_literal_fields_get_one_type():
    doc = foxglove.json_schema(schemas.PlannerStatus, "PlannerStatus")
    assert doc["properties"]["completion"]["type"] == "object"  # Completion | None
    assert doc["properties"]["completion"]["title"] == "Completion"
    traj = foxglove.json_schema(Trajectory, "Trajectory")
    assert traj["properties"]["source"] == {"type": "string", "enum": ["ebrake", "optimizer", "stop"]}
    threat = foxglove.json_schema(schemas.ThreatAssessment, "ThreatAssessment")
    assert threat["properties"]["forward_distance_m"]["type"] == "number"


def test_sdf_grid_rows_run_south_to_north_from_the_south_west_corner():
    # 2 rows x 3 cols at 0.5 m around (10, 20); SdfTile row 0 is the NORTH edge (paper VI-A)
    tile = _tile(2, 3, [[1, 2, 3], [4, 5, 6]])
    grid = foxglove.sdf_grid(tile, log_ns=1_500_000_000)
    assert grid.pose.position == foxglove.Vector3(9.25, 19.5, 0.0)  # (cx - 3*0.5/2, cy - 2*0.5/2)
    assert grid.pose.orientation == foxglove.IDENTITY
    assert (grid.column_count, grid.row_stride, grid.cell_stride) == (3, 12, 4)
    assert grid.cell_size == foxglove.Vector2(0.5, 0.5)
    assert grid.timestamp == foxglove.Time(1, 500_000_000)
    cells = np.frombuffer(grid.data, dtype="<f4").reshape(2, 3)
    assert cells.tolist() == [[4, 5, 6], [1, 2, 3]]  # Foxglove row 0 = south
    # the same world point reads the same cell both ways
    for x, y in ((9.3, 20.4), (10.6, 19.6), (10.1, 20.1)):
        col, row = math.floor((x - 10.0 + 0.75) / 0.5), math.floor((0.5 - (y - 20.0)) / 0.5)  # VI-A
        gcol, grow = math.floor((x - 9.25) / 0.5), math.floor((y - 19.5) / 0.5)  # Foxglove Grid
        assert np.frombuffer(tile.data, np.float32).reshape(2, 3)[row, col] == cells[grow, gcol]


def test_sdf_grid_refuses_a_tile_whose_data_does_not_fit():
    tile = msgspec.structs.replace(_tile(2, 3, [0] * 6), data=b"\x00" * 8)
    assert foxglove.sdf_grid(tile, 0) is None


def test_footprint_cube_centre_is_ahead_of_the_rear_axle():
    cube = footprint_cube(BOX, 1.0, 2.0, math.pi / 2)
    # 2 m long, 0.5 m behind the axle: centre 0.5 m ahead of the axle, heading north
    assert (cube.pose.position.x, cube.pose.position.y) == pytest.approx((1.0, 2.5))
    assert cube.pose.position.z == pytest.approx(0.5)
    q = cube.pose.orientation
    assert (q.x, q.y, q.z, q.w) == pytest.approx((0, 0, math.sqrt(0.5), math.sqrt(0.5)))
    assert cube.size == foxglove.Vector3(2.0, 1.0, 1.0)
    xs, ys = footprint_outline(BOX, 1.0, 2.0, math.pi / 2)
    assert xs == pytest.approx([1.5, 1.5, 0.5, 0.5]) and ys == pytest.approx([1.5, 3.5, 3.5, 1.5])


def _encode(msg) -> bytes:
    return schemas.encode(msg)


def _scene_inputs():
    return {
        keys.STATE.for_vehicle(V): VehicleState(_h(), 1.0, 2.0, 0.0, 0.5, 0.0),
        keys.GROUND_TRUTH.for_vehicle(V): GroundTruth(_h(), 1.1, 2.0, 0.0, 0.5, 0.0, False, 1.0),
        keys.TRAJECTORY.for_vehicle(V): Trajectory(_h(), 0, [1.0, 1.5], [2.0, 2.0], [0.0] * 2, [0.5] * 2, [0.0] * 2,
                                                   [0.1, 0.2], "optimizer"),
        keys.PATH.for_vehicle(V): GlobalPath(_h(), "r", 0, [0.0, 5.0], [2.0, 2.0], [0.0] * 2, [1.0] * 2, [0.0] * 2,
                                             [1, 1], [0, 0]),
        keys.OBSTACLES.for_vehicle(V): PerceivedObstacles(_h(), [Obstacle("p", "pedestrian", 4.0, 3.0, 0.3)]),
    }


def test_scene_holds_footprints_trajectory_path_and_obstacles_and_validates():
    viz = Visualizer(BOX)
    out = []
    for i, (key, msg) in enumerate(_scene_inputs().items()):
        out += viz.observe(key, _encode(msg), log_ns=i)  # all within 100 ms: only the first is drawn at once
    out += viz.observe(keys.STATE.for_vehicle(V), _encode(VehicleState(_h(1), 1.0, 2.0, 0.0, 0.5, 0.0)), 100_000_000)
    assert [m.topic for m in out] == ["viz/v1/scene", "viz/v1/scene"]
    assert all(m.schema_name == "foxglove.SceneUpdate" for m in out)
    doc = json.loads(out[-1].data)
    assert schema_errors(doc, SCENE) == []
    entities = {e["id"]: e for e in doc["entities"]}
    assert set(entities) == {"footprint", "footprint_truth", "trajectory", "global_path", "obstacles"}
    assert all(e["frame_id"] == "map" for e in entities.values())
    assert [(p["x"], p["y"]) for p in entities["trajectory"]["lines"][0]["points"]] == [(1.0, 2.0), (1.5, 2.0)]
    assert entities["footprint_truth"]["lines"][0]["type"] == 1  # LINE_LOOP
    (cyl,) = entities["obstacles"]["cylinders"]
    assert (cyl["pose"]["position"]["x"], cyl["size"]["x"]) == (4.0, pytest.approx(0.6))
    assert doc["entities"][0]["timestamp"] == {"sec": 0, "nsec": 100_000_000}


def test_grid_message_validates_and_carries_base64_cells():
    viz = Visualizer(BOX)
    tile = _tile(2, 3, [[0, 0.5, 1], [0, 0, 0]])
    (msg,) = viz.observe(keys.SDF.for_vehicle(V), _encode(tile), log_ns=5)
    assert (msg.topic, msg.schema_name) == ("viz/v1/sdf", "foxglove.Grid")
    doc = json.loads(msg.data)
    assert schema_errors(doc, GRID) == []
    cells = np.frombuffer(base64.b64decode(doc["data"]), "<f4").reshape(2, 3)
    assert cells.tolist() == [[0, 0, 0], [0, 0.5, 1]]
    assert doc["fields"] == [{"name": "cost", "offset": 0, "type": 7}]


def test_at_most_ten_per_second_per_vehicle_and_topic():
    viz = Visualizer(BOX, max_rate_hz=10.0)
    out = []
    for i in range(100):  # 2 s of 50 Hz state for two vehicles, 10 Hz tiles arriving a little early
        t = i * 20_000_000
        for v in ("a", "b"):
            out += viz.observe(keys.STATE.for_vehicle(v), _encode(VehicleState(Header(v, i, t), 0, 0, 0, 0, 0)), t)
            if i % 5 == 0:
                tile = _tile(2, 2, [0] * 4)
                out += viz.observe(keys.SDF.for_vehicle(v), _encode(tile), t - 1_000_000)
    for topic in ("viz/a/scene", "viz/b/scene", "viz/a/sdf", "viz/b/sdf"):
        times = [m.log_ns for m in out if m.topic == topic]
        assert 18 <= len(times) <= 20, topic
        assert min(np.diff(times)) >= 100_000_000


def test_malformed_and_foreign_samples_draw_nothing():
    viz = Visualizer(BOX)
    assert viz.observe(keys.STATE.for_vehicle(V), b'{"header": 1}', 0) == [
        foxglove.VizMessage("viz/v1/scene", "foxglove.SceneUpdate", b'{"deletions":[],"entities":[]}', 0)
    ]
    assert viz.observe("fleet/v1/alive/threat", b'{"alive":true}', 1) == []
    assert viz.observe("elsewhere", b"x", 2) == []
    assert viz.observe(keys.SDF.for_vehicle("v2"), b"not json", 3) == []
    with pytest.raises(ValueError):
        Visualizer(BOX, max_rate_hz=0.0)
