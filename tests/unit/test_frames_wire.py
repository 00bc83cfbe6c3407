"""Time-indexed tiles into the planner core: which frame a step reads, the tile's age from recorded stamps, and
the one-frame tile unchanged (services/local_planner/core/frames.py, wire.py); and the node's stale-command
decision, recorded so replay reproduces it (node.py)."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest

from common.schemas import GlobalPath, Header, PlannerCommand, SdfTile, VehicleState
from common.vehicle import load_vehicle
from services.local_planner.core import Planner, PlannerState, TileIn
from services.local_planner.core.frames import step_frames, tile_age_s
from services.local_planner.core.planner import REASON_INVALID_SDF
from services.local_planner.node import Decision, PlannerNode, Planners, Snapshot
from services.local_planner.wire import tile_frames_in, tile_in
from tests import factories as F

RES = 0.2


def sdf(frames: np.ndarray, stamp_ns: int, step_s: float) -> SdfTile:
    n, rows, cols = frames.shape
    return SdfTile(Header("v", 0, stamp_ns), 0.0, 0.0, RES, rows, cols, frames.astype(np.float32).tobytes(),
                   frames=n, frame_step_s=step_s if n > 1 else 0.0)


def framed(n: int, step_s: float, age_s: float) -> TileIn:
    stack = np.zeros((n, 4, 4), np.float32)
    return TileIn(stack[0], 0.0, 0.0, RES, frames=stack, frame_step_s=step_s, age_s=age_s)


def test_a_step_reads_the_frame_nearest_its_time_since_the_tiles_stamp():
    # dt 0.1, frames 0.25 s apart, the tile 0.05 s old: t = 0.15, 0.25, ..., 0.95 -> t / 0.25 = 0.6, 1.0, 1.4,
    # 1.8, 2.2, 2.6, 3.0, 3.4, 3.8 -> nearest 1, 1, 1, 2, 2, 3, 3, 3, 4, held at the last frame (4 frames: 3).
    assert step_frames(framed(4, 0.25, 0.05), 9, 0.1).tolist() == [1, 1, 1, 2, 2, 3, 3, 3, 3]
    # Fresh: t = 0.1 .. 0.4 -> 0.4, 0.8, 1.2, 1.6 -> 0, 1, 1, 2.
    assert step_frames(framed(7, 0.25, 0.0), 4, 0.1).tolist() == [0, 1, 1, 2]
    # A tie goes to the later frame: t = 0.125 -> 0.5 -> frame 1.
    assert step_frames(framed(3, 0.25, 0.025), 1, 0.1).tolist() == [1]


def test_a_one_frame_tile_reads_frame_zero_at_every_step():
    assert step_frames(F.empty_tile(4, 4, RES), 5, 0.1).tolist() == [0] * 5


def test_the_age_is_the_cycle_minus_the_stamp_and_never_negative():
    assert tile_age_s(1_300_000_000, 1_000_000_000) == pytest.approx(0.3)
    assert tile_age_s(1_000_000_000, 1_200_000_000) == 0.0  # stamped after the cycle: fresh


def test_a_one_frame_wire_tile_is_the_tile_it_always_was():
    cells = np.arange(12, dtype=np.float32).reshape(1, 3, 4)
    msg = sdf(cells, 5_000_000, 0.0)
    a, b = tile_frames_in(msg, 105_000_000), tile_in(msg)
    assert a.frames is None and a.n_frames == 1 and a.data.tobytes() == b.data.tobytes()
    assert a.age_s == pytest.approx(0.1)


def test_a_multi_frame_wire_tile_carries_every_frame_and_its_age():
    cells = np.arange(3 * 2 * 2, dtype=np.float32).reshape(3, 2, 2)
    msg = sdf(cells, 1_000_000_000, 0.25)
    tile = tile_frames_in(msg, 1_150_000_000)
    assert tile.n_frames == 3 and tile.frames.tolist() == cells.tolist() and tile.data.tolist() == cells[0].tolist()
    assert tile.frame_step_s == 0.25 and tile.age_s == pytest.approx(0.15)
    assert tile_in(msg).data.tolist() == cells.max(axis=0).tolist()  # a consumer that cannot read frames


@pytest.mark.parametrize("bad", [dict(frame_step_s=0.0), dict(age_s=float("nan")), dict(age_s=-0.1),
                                 dict(frames=np.zeros((2, 3, 3), np.float32)),
                                 dict(frames=np.zeros((2, 4, 4), np.float64))])
def test_frames_the_sweep_cannot_read_are_an_invalid_sdf(bad):
    planner = Planner(F.params("golf_cart"))
    stack = np.zeros((2, 4, 4), np.float32)
    fields = dict(frames=stack, frame_step_s=0.25, age_s=0.0) | bad
    tile = TileIn(stack[0], 0.0, 0.0, RES, **fields)
    out, _ = planner.step(PlannerState(), F.inputs(F.state(), F.straight_path(10.0), tile))
    assert out.trajectory.reason == REASON_INVALID_SDF


def test_a_crossing_predicted_where_the_vehicle_has_already_passed_does_not_stop_it():
    """A pedestrian predicted to step onto the route 1 m ahead of the rear axle 1.25 s from now (frames 5 and 6),
    when a vehicle at 2 m/s is long past. Read as the cell-wise maximum the vehicle's own body is on it at once
    and every candidate fails the hard cut; read frame by frame every step's frame is clear where the body is."""
    planner = Planner(F.params("golf_cart"))
    s = F.state(0.0, 0.0, 0.0, 2.0)
    path = F.straight_path(40.0)
    clear = F.world_tile([], 0.0, 0.0).data
    walker = F.world_tile([(0.9, -3.0, 1.3, 3.0)], 0.0, 0.0).data
    stack = np.ascontiguousarray(np.stack([clear] * 5 + [walker] * 2))
    moving = TileIn(stack[0], 0.0, 0.0, 0.2, frames=stack, frame_step_s=0.25, age_s=0.0)
    smeared = TileIn(stack.max(axis=0), 0.0, 0.0, 0.2)
    out_moving, _ = planner.step(PlannerState(), F.inputs(s, path, moving))
    out_smeared, _ = planner.step(PlannerState(), F.inputs(s, path, smeared))
    assert out_moving.trajectory.source == "optimizer"
    assert out_moving.diagnostics.n_feasible == planner.params.optimizer.n_candidates
    assert out_smeared.trajectory.source == "stop" and out_smeared.diagnostics.n_feasible == 0


def node_snapshot(stamp_ns: int) -> Snapshot:
    h = lambda seq=0: Header("v", seq, stamp_ns)  # noqa: E731
    n = 160
    x = (np.arange(n) * 0.25).tolist()
    path = GlobalPath(h(), "r1", 0, x, [0.0] * n, [0.0] * n, [2.0] * n, [0.0] * n, [1] * n, [0] * n)
    clear = F.world_tile([], 0.0, 0.0).data
    walker = F.world_tile([(0.9, -3.0, 1.3, 3.0)], 0.0, 0.0).data
    frames = np.stack([clear] * 5 + [walker] * 2)
    return Snapshot(state=VehicleState(h(), 0.0, 0.0, 0.0, 2.0, 0.0), path=path, sdf=sdf(frames, stamp_ns, 0.25),
                    command=PlannerCommand(h(), True, "open_area_following", "r1"))


def test_the_node_reads_frames_by_recorded_stamps_only():
    """Two nodes given the same snapshot and cycle time publish the same trajectory to the bit (replay's
    case); the tile's age, read from the stamps, picks the frames: the same tile a second older reads later
    frames at every step."""
    snap = node_snapshot(10_000_000_000)
    cycle = 10_100_000_000
    outs = [PlannerNode("v", Planners(load_vehicle("golf_cart"), "open_area_following", {})).cycle(snap, cycle)
            for _ in range(2)]
    a, b = (msgspec.json.encode(msgspec.structs.replace(o.trajectory, header=None)) for o in outs)
    assert a == b and outs[0].trajectory.source == "optimizer"
    late = PlannerNode("v", Planners(load_vehicle("golf_cart"), "open_area_following", {})).cycle(snap, cycle + 10**9)
    assert late.plan.diagnostics.n_feasible < outs[0].plan.diagnostics.n_feasible  # frames 5-6 from 0.1 s on, where it still is


def test_a_stale_command_is_a_recorded_decision_and_the_route_is_kept():
    node = PlannerNode("v", Planners(load_vehicle("golf_cart"), "open_area_following", {}))
    fresh = node_snapshot(10_000_000_000)
    out = node.cycle(fresh, 10_000_000_000)
    assert out.trajectory.source == "optimizer" and out.trajectory.inputs.unavailable == ""
    stale = Snapshot(**{**fresh.__dict__, "command_age_s": 5.1})
    out = node.cycle(stale, 10_100_000_000)
    assert (out.trajectory.reason, out.trajectory.inputs.unavailable) == ("stale_command", "stale_command")
    assert out.trajectory.source == "stop" and out.status.route_id == "r1" and node.state.route_id == "r1"
    replayed = node.plan(fresh, Decision(out.trajectory.inputs.unavailable, False), 10_100_000_000)  # replay's path
    assert replayed.trajectory.reason == "stale_command"
    assert node.cycle(fresh, 10_200_000_000).trajectory.source == "optimizer"  # a fresh command drives on
