"""The predictive threat's time-indexed SDF frames: the tile conventions (row 0 north, the pixel transform),
frame k at k * frame_step_s, frame 0 against the baseline, disks grown with the prediction's uncertainty,
coasting tracks, and bit-identical tiles for the same inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.scenario import load_scenario
from common.schemas import Header, Obstacle, PerceivedObstacles, VehicleState
from services.threat import registry
from services.threat.core import ThreatParams

SCENARIO = load_scenario("construction_pedestrian")  # tiles 200 x 200 at 0.15 m, inflation 0.5 m
CX, CY = 20.0, 8.0  # a free stretch of the yard: the static tile is 0 within 6 m of it
STATE = VehicleState(header=Header(vehicle="v", seq=1, stamp_ns=0), x=CX, y=CY, psi=0.0, v=0.0, delta=0.0)


def build(**model):
    return registry.from_scenario("predictive", SCENARIO, ThreatParams(model=model))


def cell(x: float, y: float, spec) -> tuple[int, int]:
    """(row, col) by the tile's pixel transform, written out (services/threat/README.md, "The tile")."""
    r = spec.resolution_m
    return math.floor((spec.rows * r / 2 - (y - CY)) / r), math.floor((x - CX + spec.cols * r / 2) / r)


def msg(t_ns: int, obstacles: list[Obstacle]) -> PerceivedObstacles:
    return PerceivedObstacles(header=Header(vehicle="v", seq=t_ns // 100_000_000, stamp_ns=t_ns), obstacles=obstacles)


def walk(model, obstacle_at, steps: int):
    """observe `steps` messages at 10 Hz; returns the state and the last obstacles."""
    mstate = model.initial_state()
    obstacles = []
    for i in range(steps):
        obstacles = obstacle_at(i * 0.1)
        mstate = model.observe(mstate, msg(i * 100_000_000, obstacles))
    return mstate, obstacles


def test_frames_shape_and_step():
    model = build()
    tiles = model.sdf(model.initial_state(), STATE, [], 0)
    assert (model.frames, model.frame_step_s) == (7, 0.25)
    assert tiles.shape == (7, 200, 200) and tiles.dtype == np.float32 and tiles.flags.c_contiguous
    static = registry.from_scenario("baseline", SCENARIO).sdf(None, STATE, [], 0)[0]
    assert all(np.array_equal(t, static) for t in tiles)  # no obstacles: the static world in every frame
    one = build(frames=1)
    assert (one.frames, one.frame_step_s) == (1, 0.0)
    assert one.sdf(one.initial_state(), STATE, [], 0).shape == (1, 200, 200)


def test_frame_k_has_the_obstacle_where_it_will_be_k_steps_on_row_0_north():
    model = build(growth_sigmas=0.0)  # where the disk is; how it grows: the growth tests below
    spec = model.spec
    ob = Obstacle(id="p", kind="pedestrian", x=CX + 2.0, y=CY + 3.0, radius_m=0.3, vx=2.0, vy=0.0)
    tiles = model.sdf(model.initial_state(), STATE, [ob], 0)  # never observed: constant velocity from where it is
    row0, col0 = cell(ob.x, ob.y, spec)
    for k in range(7):
        row, col = cell(ob.x + 2.0 * 0.25 * k, ob.y, spec)
        assert row == row0 < spec.rows // 2  # north of the centre: the upper half
        assert tiles[k][row, col] == 1.0
        south_row, _ = cell(ob.x, CY - 3.0, spec)
        assert tiles[k][south_row, col] == 0.0  # its mirror south of the centre is free
    assert tiles[0][row0, col0] == 1.0 and all(tiles[k][row0, col0] < 1.0 for k in range(2, 7))
    assert tiles[6][row0, col0] == 0.0  # 3 m on: where it was is free again


def test_frame_0_is_the_baselines_tile_for_the_same_obstacles():
    """What differs in general (README.md, "Frames"): a confirmed track's disk sits at its filtered position
    predicted to the tile's stamp (the baseline: at the measured one) and a coasting track is drawn too."""
    model, baseline = build(), registry.from_scenario("baseline", SCENARIO)
    obstacles = [Obstacle(id="a", kind="pedestrian", x=CX + 1.0, y=CY - 2.0, radius_m=0.3, vx=1.0, vy=0.5),
                 Obstacle(id="b", kind="vehicle", x=CX - 4.0, y=CY + 1.0, radius_m=1.2, vx=-3.0, vy=0.0),
                 Obstacle(id="c", kind="static", x=CX + 5.0, y=CY + 5.0, radius_m=0.5)]
    mstate = model.observe(model.initial_state(), msg(0, obstacles))  # new tracks: at their measurements
    assert np.array_equal(model.sdf(mstate, STATE, obstacles, 0)[0], baseline.sdf(None, STATE, obstacles, 0)[0])
    # Confirmed tracks of obstacles standing still: the filter stays on the measurements.
    still = [Obstacle(id=o.id, kind=o.kind, x=o.x, y=o.y, radius_m=o.radius_m) for o in obstacles]
    mstate = model.initial_state()
    for i in range(5):
        mstate = model.observe(mstate, msg(i * 100_000_000, still))
    assert all(tr.confirmed(model.mp.tracker) for tr in mstate.tracks.tracks)
    t = 4 * 100_000_000
    assert np.array_equal(model.sdf(mstate, STATE, still, t)[0], baseline.sdf(None, STATE, still, t)[0])


def test_a_tracked_disk_grows_with_its_uncertainty_up_to_the_cap():
    model = build(growth_sigmas=2.0, max_growth_m=0.4)
    mstate, obstacles = walk(model, lambda t: [Obstacle(id="p", kind="pedestrian", x=CX - 3.0 + 1.2 * t, y=CY,
                                                        radius_m=0.3, vx=1.2, vy=0.0)], 15)
    now = 14 * 100_000_000
    predicted = model.reckon(mstate, obstacles, now)
    radius = model.disks_at(predicted, np.arange(7) * 0.25, now, model.mp.growth_sigmas)[0, :, 4]
    assert radius[0] == 0.3  # at the track's update: no prediction yet, no growth
    assert radius[1] > radius[0] and np.all(np.diff(radius) >= 0) and radius[-1] == pytest.approx(0.3 + 0.4)
    # In the tiles: the disk's width along its row (cells at 1.0) grows frame by frame.
    tiles = model.sdf(mstate, STATE, obstacles, now)
    row, _ = cell(CX, CY, model.spec)
    widths = [int((tiles[k][row] == 1.0).sum()) for k in range(7)]
    assert widths[-1] > widths[0] and widths == sorted(widths)


def test_a_standing_pedestrian_is_drawn_as_it_stands_in_every_frame():
    """Its disk does not grow (README.md, "Uncertainty"): every frame is the baseline's tile. Grown, the planner
    swerves round a pedestrian waiting beside the route without slowing for it."""
    model, baseline = build(), registry.from_scenario("baseline", SCENARIO)
    still = [Obstacle(id="p", kind="pedestrian", x=CX + 3.0, y=CY - 1.5, radius_m=0.3)]
    mstate, _ = walk(model, lambda t: still, 15)
    now = 14 * 100_000_000
    assert all(tr.confirmed(model.mp.tracker) for tr in mstate.tracks.tracks)
    radius = model.disks_at(model.reckon(mstate, still, now), np.arange(7) * 0.25, now, 2.0)[0, :, 4]
    assert np.all(radius == 0.3)
    tiles = model.sdf(mstate, STATE, still, now)
    assert all(np.array_equal(t, baseline.sdf(None, STATE, still, now)[0]) for t in tiles)


def test_a_faster_walker_s_disk_grows_faster_in_proportion_to_its_speed():
    """2 sigma = 2 * sigma_rate_cv[pedestrian, k] * speed (steady walkers: constant velocity), below the cap."""
    model = build(growth_sigmas=2.0, max_growth_m=5.0)
    rate = model.motion.sigma_rate_cv[0]
    grown = {}
    for speed in (0.7, 1.4):
        mstate, obstacles = walk(model, lambda t: [Obstacle(id="p", kind="pedestrian", x=CX - 3.0 + speed * t,
                                                            y=CY, radius_m=0.3, vx=speed, vy=0.0)], 15)
        now = 14 * 100_000_000
        predicted = model.reckon(mstate, obstacles, now)
        assert not predicted[0].pred.learned
        grown[speed] = model.disks_at(predicted, model.horizons_s, now, 2.0)[0, :, 4] - 0.3
        assert grown[speed] == pytest.approx(2.0 * rate * speed, rel=1e-6)
    assert np.all(grown[1.4] > grown[0.7])


def test_a_track_missed_by_perception_stays_in_the_tiles_for_max_coast_s():
    model = build()
    walker = lambda t: [Obstacle(id="p", kind="pedestrian", x=CX + 1.2 * t, y=CY + 2.0, radius_m=0.3, vx=1.2)]
    mstate, _ = walk(model, walker, 5)
    row, col = cell(CX + 1.2 * 0.6, CY + 2.0, model.spec)
    mstate = model.observe(mstate, msg(600_000_000, []))  # a dropout
    assert model.sdf(mstate, STATE, [], 600_000_000)[0][row, col] == 1.0  # where it went on walking
    gone = model.sdf(mstate, STATE, [], 1_000_000_000)  # 0.6 s since its last update > max_coast_s 0.5
    assert not np.any(gone[0] != model.sdf(model.initial_state(), STATE, [], 0)[0])


def test_the_same_inputs_give_bit_identical_tiles():
    def run() -> list[bytes]:
        model = build()
        mstate = model.initial_state()
        out = []
        for i in range(20):
            t = i * 0.1
            obstacles = [Obstacle(id="p", kind="pedestrian", x=CX + 0.9 * t - 0.1 * t * t, y=CY - 3.0 + t,
                                  radius_m=0.3, vx=0.9 - 0.2 * t, vy=1.0),
                         Obstacle(id="v", kind="vehicle", x=CX - 8.0 + 4.0 * t, y=CY + 4.0, radius_m=1.2, vx=4.0)]
            mstate = model.observe(mstate, msg(i * 100_000_000, obstacles[: 1 + i % 2]))
            result, mstate = model.assess(mstate, STATE, obstacles[: 1 + i % 2], i * 100_000_000 + 30_000_000)
            out.append(model.sdf(mstate, STATE, obstacles[: 1 + i % 2], i * 100_000_000 + 30_000_000).tobytes())
        return out

    assert run() == run()


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_non_finite_obstacle_is_skipped(bad):
    import msgspec

    model = build()
    good = Obstacle(id="p", kind="pedestrian", x=CX + 1.0, y=CY, radius_m=0.3)
    broken = Obstacle(id="q", kind="pedestrian", x=0.0, y=CY, radius_m=0.3)
    msgspec.structs.force_setattr(broken, "x", bad)  # past the schema's own check, as a buggy producer might
    mstate = model.observe(model.initial_state(), msg(0, [good, broken]))
    assert [tr.obstacle_id for tr in mstate.tracks.tracks] == ["p"]
    tiles = model.sdf(mstate, STATE, [good, broken], 0)
    assert np.array_equal(tiles, model.sdf(mstate, STATE, [good], 0))
    result, _ = model.assess(mstate, STATE, [good, broken], 0)
    assert result.obstacle_id in ("", "p")
