"""Foxglove viz topics: SDK messages decoded with the SDK's own schema, hand-checked geometry, the rate limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from foxglove.messages import Grid, SceneUpdate

from common import keys, schemas
from common.schemas import (
    GlobalPath,
    GroundTruth,
    Header,
    Obstacle,
    PerceivedObstacles,
    PlannerConfig,
    SdfTile,
    Trajectory,
    VehicleState,
)
from services.recorder import viz
from services.recorder.viz import FootprintBox, Visualizer, footprint_outline
from tests.recorder_helpers import decode_viz

BOX = FootprintBox(length_m=2.0, width_m=1.0, rear_overhang_m=0.5)
V = "v1"
LINE_STRIP, LINE_LOOP = 0, 1  # foxglove.LinePrimitive.Type
FLOAT32 = 7  # foxglove.PackedElementField.NumericType


def _h(seq: int = 0) -> Header:
    return Header(vehicle=V, seq=seq, stamp_ns=seq)


def _tile(rows: int, cols: int, values, cx: float = 10.0, cy: float = 20.0, r: float = 0.5,
          vehicle: str = V) -> SdfTile:
    data = np.asarray(values, dtype=np.float32).reshape(rows, cols).tobytes()
    return SdfTile(Header(vehicle, 0, 0), center_x=cx, center_y=cy, resolution_m=r, rows=rows, cols=cols, data=data)


def test_viz_messages_are_the_sdks_types_with_its_protobuf_schemas():
    for message_type, name in ((SceneUpdate, "foxglove.SceneUpdate"), (Grid, "foxglove.Grid")):
        schema = message_type.get_schema()
        assert (schema.name, schema.encoding) == (name, "protobuf")
    grid = viz.sdf_grid(_tile(1, 1, [0.0]), 0)
    assert isinstance(grid, Grid) and isinstance(viz.scene_update({}, BOX, 0), SceneUpdate)


def test_sdf_grid_rows_run_south_to_north_from_the_south_west_corner():
    # 2 x 3 tile centred on (10, 20), 0.5 m cells; row 0 = north edge (VI-A)
    values = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.5]]
    tile = _tile(2, 3, values)
    grid = decode_viz(viz.sdf_grid(tile, log_ns=1_500_000_001))
    assert grid.frame_id == "map" and (grid.timestamp.seconds, grid.timestamp.nanos) == (1, 500_000_001)
    assert (grid.pose.position.x, grid.pose.position.y) == (9.25, 19.5)  # south-west corner
    q = grid.pose.orientation
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)
    assert (grid.column_count, grid.row_stride, grid.cell_stride) == (3, 12, 4)
    assert (grid.cell_size.x, grid.cell_size.y) == (0.5, 0.5)
    assert [(f.name, f.offset, f.type) for f in grid.fields] == [("cost", 0, FLOAT32)]
    cells = np.frombuffer(grid.data, np.float32).reshape(2, 3)
    assert cells.tolist() == [[0.0, 0.0, 0.5], [1.0, 0.0, 0.0]]  # grid row 0 = the tile's south row
    # A world point reads the same cell both ways
    for x, y in ((9.3, 20.4), (10.6, 19.6), (10.1, 20.1)):
        col, row = math.floor((x - 10.0 + 0.75) / 0.5), math.floor((0.5 - (y - 20.0)) / 0.5)  # VI-A
        gcol, grow = math.floor((x - 9.25) / 0.5), math.floor((y - 19.5) / 0.5)  # Foxglove Grid
        assert np.frombuffer(tile.data, np.float32).reshape(2, 3)[row, col] == cells[grow, gcol]


def test_footprint_cube_centre_is_ahead_of_the_rear_axle():
    cube = decode_viz(viz.scene_update({"state": VehicleState(_h(), 1.0, 2.0, math.pi / 2, 0, 0)}, BOX, 0)
                      ).entities[0].cubes[0]
    # 2 m long, 0.5 m behind the axle: centre 0.5 m ahead of the axle, heading north
    assert (cube.pose.position.x, cube.pose.position.y) == pytest.approx((1.0, 2.5))
    assert cube.pose.position.z == pytest.approx(0.5)
    q = cube.pose.orientation
    assert (q.x, q.y, q.z, q.w) == pytest.approx((0, 0, math.sqrt(0.5), math.sqrt(0.5)))
    assert (cube.size.x, cube.size.y, cube.size.z) == (2.0, 1.0, 1.0)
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


def test_scene_holds_footprints_trajectory_path_and_obstacles():
    visualizer = Visualizer(BOX)
    out = []
    for i, (key, msg) in enumerate(_scene_inputs().items()):
        out += visualizer.observe(key, _encode(msg), log_ns=i)  # all within 100 ms: only the first is drawn at once
    state = VehicleState(_h(1), 1.0, 2.0, 0.0, 0.5, 0.0)
    out += visualizer.observe(keys.STATE.for_vehicle(V), _encode(state), 100_000_000)
    assert [m.topic for m in out] == ["viz/v1/scene", "viz/v1/scene"]
    assert all(isinstance(m.message, SceneUpdate) for m in out)
    scene = decode_viz(out[-1].message)
    entities = {e.id: e for e in scene.entities}
    assert list(entities) == ["footprint", "footprint_truth", "trajectory", "global_path", "obstacles"]
    assert all(e.frame_id == "map" for e in entities.values())
    assert all((e.lifetime.seconds, e.lifetime.nanos) == (0, 0) for e in entities.values())  # until replaced
    assert [(p.x, p.y) for p in entities["trajectory"].lines[0].points] == [(1.0, 2.0), (1.5, 2.0)]
    assert entities["trajectory"].lines[0].type == LINE_STRIP
    assert entities["footprint_truth"].lines[0].type == LINE_LOOP
    assert len(entities["footprint_truth"].lines[0].points) == 4
    (cyl,) = entities["obstacles"].cylinders
    assert (cyl.pose.position.x, cyl.pose.position.y, cyl.size.x) == (4.0, 3.0, pytest.approx(0.6))
    assert (scene.entities[0].timestamp.seconds, scene.entities[0].timestamp.nanos) == (0, 100_000_000)


def test_the_planners_published_footprint_replaces_the_default():
    visualizer = Visualizer(BOX)
    profile = {"name": "cart", "length_m": 3.0, "width_m": 1.4, "rear_overhang_m": 0.4, "wheelbase_m": 2.0}
    config = PlannerConfig(_h(), vehicle_profile=profile, default_context="c")
    assert visualizer.observe(keys.PLANNER_CONFIG.for_vehicle(V), _encode(config), 0) == []
    (msg,) = visualizer.observe(keys.STATE.for_vehicle(V), _encode(VehicleState(_h(), 0, 0, 0, 0, 0)), 1)
    cube = decode_viz(msg.message).entities[0].cubes[0]
    assert (cube.size.x, cube.size.y) == pytest.approx((3.0, 1.4))
    assert cube.pose.position.x == pytest.approx(1.1)  # 3.0 / 2 - 0.4 ahead of the axle
    # another vehicle keeps the default; a profile without a footprint changes nothing
    (other,) = visualizer.observe(keys.STATE.for_vehicle("v2"), _encode(VehicleState(Header("v2", 0, 0), 0, 0, 0, 0,
                                                                                        0)), 2)
    assert decode_viz(other.message).entities[0].cubes[0].size.x == pytest.approx(2.0)
    bare = PlannerConfig(_h(), vehicle_profile={"name": "x"}, default_context="c")
    assert viz.footprint_of(bare) is None


def test_grid_message_carries_the_cells():
    visualizer = Visualizer(BOX)
    tile = _tile(2, 3, [[0, 0.5, 1], [0, 0, 0]])
    (msg,) = visualizer.observe(keys.SDF.for_vehicle(V), _encode(tile), log_ns=5)
    assert msg.topic == "viz/v1/sdf" and isinstance(msg.message, Grid)
    grid = decode_viz(msg.message)
    assert np.frombuffer(grid.data, "<f4").reshape(2, 3).tolist() == [[0, 0, 0], [0, 0.5, 1]]


def test_at_most_ten_per_second_per_vehicle_and_topic():
    visualizer = Visualizer(BOX, max_rate_hz=10.0)
    out = []
    for i in range(100):  # 2 s of 50 Hz state for two vehicles, 10 Hz tiles arriving a little early
        t = i * 20_000_000
        for v in ("a", "b"):
            state = VehicleState(Header(v, i, t), 0, 0, 0, 0, 0)
            out += visualizer.observe(keys.STATE.for_vehicle(v), _encode(state), t)
            if i % 5 == 0:
                tile = _tile(2, 2, [0] * 4, vehicle=v)
                out += visualizer.observe(keys.SDF.for_vehicle(v), _encode(tile), t - 1_000_000)
    for topic in ("viz/a/scene", "viz/b/scene", "viz/a/sdf", "viz/b/sdf"):
        times = [m.log_ns for m in out if m.topic == topic]
        assert 18 <= len(times) <= 20, topic
        assert min(np.diff(times)) >= 100_000_000


def test_malformed_and_foreign_samples_draw_nothing():
    visualizer = Visualizer(BOX)
    (empty,) = visualizer.observe(keys.STATE.for_vehicle(V), b'{"header": 1}', 0)
    assert empty.topic == "viz/v1/scene" and list(decode_viz(empty.message).entities) == []
    assert visualizer.observe("fleet/v1/alive/threat", b'{"alive":true}', 1) == []
    assert visualizer.observe("elsewhere", b"x", 2) == []
    assert visualizer.observe(keys.SDF.for_vehicle("v2"), b"not json", 3) == []
    assert visualizer.observe(keys.PLANNER_CONFIG.for_vehicle(V), b"not json", 4) == []
    # another vehicle's tile on this vehicle's key (docs/wire-rules.md): not drawn
    assert visualizer.observe(keys.SDF.for_vehicle(V), _encode(_tile(1, 1, [0.0], vehicle="v2")), 5) == []
    with pytest.raises(ValueError):
        Visualizer(BOX, max_rate_hz=0.0)


def test_a_time_indexed_tile_shows_its_present_frame():
    import numpy as np

    from common.schemas import Header, SdfTile
    from services.recorder.viz import sdf_grid

    frames = np.zeros((3, 2, 4), dtype=np.float32)
    frames[0, 0, 0] = 1.0  # the present: north-west cell
    frames[2] = 0.5  # a later prediction, not drawn
    tile = SdfTile(header=Header(vehicle="v", seq=0, stamp_ns=0), center_x=0.0, center_y=0.0, resolution_m=0.5,
                   rows=2, cols=4, data=frames.tobytes(), frames=3, frame_step_s=0.25)
    grid = decode_viz(sdf_grid(tile, 0))
    one_frame = decode_viz(sdf_grid(SdfTile(header=tile.header, center_x=0.0, center_y=0.0, resolution_m=0.5,
                                            rows=2, cols=4, data=frames[0].tobytes()), 0))
    assert bytes(grid.data) == bytes(one_frame.data) and len(grid.data) == 2 * 4 * 4
