"""VehicleSim core: controller, watchdog, noise by seed, actors, perception, ground truth."""

import math
from types import SimpleNamespace

import msgspec
import numpy as np
import pytest

from common.scenario import Actor, Circle, Mission, Noise, Perception, Scenario, Start, World, load_scenario
from common.schemas import Header, Trajectory
from services.vehicle_sim.core import SimParams, VehicleSim

DT = 0.02


def scenario(**over) -> Scenario:
    base = dict(
        name="test",
        vehicle="warehouse_amr",
        world=World(bounds=(-50.0, -50.0, 50.0, 50.0)),
        start=Start(x=0.0, y=0.0, psi=0.0),
        mission=Mission(waypoints=[[10.0, 0.0]]),
    )
    base.update(over)
    return Scenario(**base)


def trajectory(v: float, delta: float = 0.0, vehicle: str = "amr1") -> Trajectory:
    return Trajectory(
        header=Header(vehicle=vehicle, seq=0, stamp_ns=0),
        cycle_time_ns=0,
        x=[0.0],
        y=[0.0],
        psi=[0.0],
        v=[v],
        delta=[delta],
        t=[0.1],
        source="optimizer",
    )


def run(sim: VehicleSim, steps: int, start_k: int = 0) -> None:
    for k in range(start_k + 1, start_k + steps + 1):
        sim.step(DT, k * DT)


def test_no_trajectory_means_watchdog_and_standstill():
    sim = VehicleSim(scenario(), seed=0)
    run(sim, 50)
    gt = sim.ground_truth()
    assert gt.watchdog and gt.v == 0.0 and (gt.x, gt.y) == (0.0, 0.0)


def test_executes_point_zero():
    sim = VehicleSim(scenario(), seed=0)
    assert sim.apply_trajectory(trajectory(1.0, 0.2), 0.0) == ""
    sim.step(DT, DT)
    gt = sim.ground_truth()
    assert not gt.watchdog
    assert gt.v == pytest.approx(0.5 * DT)  # accelerating at 0.5 m/s^2 towards v[0]
    assert gt.delta > 0.0


def test_set_points_follow_the_trajectory_in_time_with_steering_preview():
    sim = VehicleSim(scenario(), seed=0, params=SimParams(steer_preview_s=0.15))
    traj = msgspec.structs.replace(trajectory(1.0), t=[0.1, 0.2, 0.3, 0.4], v=[1.0, 1.2, 1.4, 1.6],
                                   delta=[0.1, 0.2, 0.3, 0.4], x=[0.0] * 4, y=[0.0] * 4, psi=[0.0] * 4)
    assert sim.apply_trajectory(traj, 5.0) == ""
    # At receipt: speed at t[0] = 0.1 -> 1.0; steering at 0.1 + 0.15 = 0.25 -> 0.25 (linear between 0.2 and 0.3).
    v, d = sim.set_point(5.0)
    assert v == pytest.approx(1.0) and d == pytest.approx(0.25)
    # 0.1 s later: speed at 0.2 -> 1.2; steering at 0.35 -> 0.35.
    v, d = sim.set_point(5.1)
    assert v == pytest.approx(1.2) and d == pytest.approx(0.35)
    # Past the end the last point holds.
    assert sim.set_point(6.0) == pytest.approx((1.6, 0.4))


def test_trajectory_times_must_increase():
    sim = VehicleSim(scenario(), seed=0)
    traj = SimpleNamespace(t=[0.2, 0.1], v=[1.0, 1.0], delta=[0.0, 0.0])  # any TrajectoryLike, not only the wire's
    assert sim.apply_trajectory(traj, 0.0) == "trajectory times are not increasing"


def test_watchdog_trips_at_300_ms_and_brakes_at_hard_decel():
    sim = VehicleSim(scenario(), seed=0)
    sim.apply_trajectory(trajectory(1.0), 0.0)
    run(sim, 14)  # now = 0.28 s: still fresh
    gt = sim.ground_truth()
    assert not gt.watchdog
    assert gt.v == pytest.approx(14 * 0.5 * DT)  # 0.14 m/s
    sim.step(DT, 15 * DT)  # now = 0.30 s: 300 ms without a trajectory
    gt = sim.ground_truth()
    assert gt.watchdog
    assert gt.v == pytest.approx(0.14 - 2.0 * DT)  # hard decel 2.0 m/s^2: 0.10 m/s
    run(sim, 3, start_k=15)  # 0.06, 0.02, then stopped (never below zero)
    assert sim.ground_truth().v == 0.0


def test_fresh_trajectory_clears_the_watchdog():
    sim = VehicleSim(scenario(), seed=0)
    run(sim, 20)
    assert sim.ground_truth().watchdog
    sim.apply_trajectory(trajectory(0.5), 20 * DT)
    sim.step(DT, 21 * DT)
    assert not sim.ground_truth().watchdog


def test_bad_trajectories_are_rejected_and_change_nothing():
    sim = VehicleSim(scenario(), seed=0)
    # The plant guards its actuators against any TrajectoryLike (a baseline's command, too); the wire's
    # Trajectory cannot even be built this way (docs/wire-rules.md).
    assert sim.apply_trajectory(SimpleNamespace(t=[], v=[], delta=[]), 0.0) == "empty trajectory"
    assert "non-finite" in sim.apply_trajectory(SimpleNamespace(t=[0.1], v=[math.nan], delta=[0.0]), 0.0)
    with pytest.raises(ValueError, match="finite"):
        trajectory(math.nan)
    run(sim, 10)
    assert sim.ground_truth().watchdog and sim.ground_truth().v == 0.0


def test_distance_travelled_and_sim_time():
    sim = VehicleSim(scenario(start=Start(x=0.0, y=0.0, psi=0.0, v=1.0)), seed=0)
    for k in range(1, 11):
        sim.apply_trajectory(trajectory(1.0), k * DT)
        sim.step(DT, k * DT)
    gt = sim.ground_truth()
    assert gt.distance_travelled_m == pytest.approx(0.2)
    assert gt.x == pytest.approx(0.2)
    assert gt.sim_time_s == pytest.approx(0.2)


def test_collision_with_a_circle_is_counted_once():
    sc = scenario(world=World(bounds=(-50.0, -50.0, 50.0, 50.0), circles=[Circle(x=1.0, y=0.0, radius_m=0.2)]))
    sim = VehicleSim(sc, seed=0)
    assert sim.ground_truth().min_clearance_m == pytest.approx(1.0 - 0.2 - 0.65)
    for k in range(1, 101):  # 2 s: x = 0.75, the bumper is through the circle (a ghost: no physics)
        sim.apply_trajectory(trajectory(0.5), k * DT)
        sim.step(DT, k * DT)
    gt = sim.ground_truth()
    assert gt.collision and gt.min_clearance_m == 0.0 and gt.collision_count == 1
    for k in range(101, 200):  # out the other side: collision clears, the count stays
        sim.apply_trajectory(trajectory(0.5), k * DT)
        sim.step(DT, k * DT)
    gt = sim.ground_truth()
    assert not gt.collision and gt.collision_count == 1


GNSS = Noise(
    profile="custom", sigma_xy_m=0.3, sigma_psi_rad=0.02, sigma_v_mps=0.05, bias_xy_m=1.5, perception_sigma_m=0.2
)


def localizations(seed: int, noise: Noise, n: int = 20):
    sim = VehicleSim(scenario(noise=noise), seed=seed)
    out = []
    for k in range(1, n + 1):
        sim.step(DT, k * DT)
        out.append(sim.localization())
    return out


def test_noise_reproducible_by_seed():
    assert localizations(7, GNSS) == localizations(7, GNSS)
    assert localizations(7, GNSS) != localizations(8, GNSS)


def test_noise_seed_may_be_a_generator():
    a = localizations(np.random.default_rng(3), GNSS)
    assert a == localizations(3, GNSS)


def test_no_noise_profile_reports_the_truth():
    sim = VehicleSim(scenario(noise=Noise(profile="none")), seed=5)
    sim.apply_trajectory(trajectory(1.0, 0.1), 0.0)
    run(sim, 10)
    loc, gt = sim.localization(), sim.ground_truth()
    assert (loc.x, loc.y, loc.psi, loc.v, loc.delta) == (gt.x, gt.y, gt.psi, gt.v, gt.delta)


def test_gnss_bias_has_the_configured_size_and_drifts_slowly():
    biases = []
    for seed in range(300):
        sim = VehicleSim(scenario(noise=GNSS), seed=seed)
        b0 = sim.noise.bias.copy()
        run(sim, 50)  # 1 s << tau 30 s
        biases.append((b0, sim.noise.bias.copy()))
    start = np.array([b for b, _ in biases])
    rms = math.sqrt(np.mean(np.sum(start**2, axis=1)))
    assert 1.2 < rms < 1.8  # bias_xy_m = 1.5
    drift = np.array([np.linalg.norm(b1 - b0) for b0, b1 in biases])
    assert np.mean(drift) < 0.5


def walker(**over) -> Actor:
    base = dict(id="p1", kind="pedestrian", radius_m=0.3, path=[(5.0, -5.0), (5.0, 5.0)], speed_mps=1.0)
    base.update(over)
    return Actor(**base)


def test_actor_moves_along_its_path_from_start_time():
    sim = VehicleSim(scenario(actors=[walker(start_time_s=2.0)]), seed=0)
    run(sim, 100)  # now = 2.0: still waiting
    assert sim.actor_poses()["p1"] == pytest.approx((5.0, -5.0, 0.3))
    run(sim, 150, start_k=100)  # now = 5.0: 3 m along
    assert sim.actor_poses()["p1"] == pytest.approx((5.0, -2.0, 0.3))
    run(sim, 500, start_k=250)  # now = 15.0: past the end, stays there
    assert sim.actor_poses()["p1"] == pytest.approx((5.0, 5.0, 0.3))


def test_looping_actor_returns_along_the_closed_path():
    sim = VehicleSim(scenario(actors=[walker(path=[(5.0, 0.0), (7.0, 0.0)], loop=True)]), seed=0)
    run(sim, 150)  # 3 m along a 4 m closed loop: 1 m back from (7, 0)
    assert sim.actor_poses()["p1"][:2] == pytest.approx((6.0, 0.0))
    (obs,) = sim.perception()
    assert (obs.vx, obs.vy) == pytest.approx((-1.0, 0.0))


def test_start_jitter_is_seeded_and_bounded():
    def release(seed):
        sim = VehicleSim(scenario(actors=[walker(start_time_s=1.0, start_jitter_s=0.5)]), seed=seed)
        return sim.tracks[0].release_s

    assert release(1) == release(1)
    assert all(1.0 <= release(s) <= 1.5 for s in range(20))
    assert len({release(s) for s in range(5)}) == 5


def test_distance_triggered_actor_waits_for_the_vehicle():
    # Actor disk at (5, -1) r 0.3; trigger at 2 m: the bumper (x + 0.65, y -0.3) must come within reach.
    sc = scenario(actors=[walker(path=[(5.0, -1.0), (5.0, 3.0)], trigger_distance_m=2.0)])
    sim = VehicleSim(sc, seed=0)
    run(sim, 100)
    assert sim.tracks[0].release_s is None  # the vehicle has not moved
    k = 100
    while sim.tracks[0].release_s is None and k < 1000:
        k += 1
        sim.apply_trajectory(trajectory(1.0), k * DT)
        sim.step(DT, k * DT)
    fp_front = sim.ground_truth().x + 0.65
    # Gap from corner (front, -0.3) to the disk: sqrt((5 - front)^2 + 0.7^2) - 0.3 <= 2.0.
    assert math.hypot(5.0 - fp_front, 0.7) - 0.3 <= 2.0
    assert math.hypot(5.0 - fp_front + 0.05, 0.7) - 0.3 > 2.0  # one step earlier it was farther


def test_perception_reports_actors_in_range_only_never_static_obstacles():
    sc = scenario(
        world=World(bounds=(-50.0, -50.0, 50.0, 50.0), circles=[Circle(x=3.0, y=3.0, radius_m=0.5)]),
        actors=[walker(id="near", path=[(5.0, 0.0)]), walker(id="far", path=[(30.0, 0.0)])],
        perception=Perception(range_m=10.0),
    )
    sim = VehicleSim(sc, seed=0)
    sim.step(DT, DT)
    (obs,) = sim.perception()
    assert (obs.id, obs.kind, obs.x, obs.y, obs.radius_m) == ("near", "pedestrian", 5.0, 0.0, 0.3)


def test_perception_carries_localization_bias_and_noise():
    sc = scenario(actors=[walker(path=[(5.0, 0.0)])], noise=GNSS)
    sim = VehicleSim(sc, seed=4)
    sim.step(DT, DT)
    offsets = []
    for _ in range(200):
        (obs,) = sim.perception()
        offsets.append((obs.x - 5.0, obs.y))
    mean = np.mean(offsets, axis=0)
    assert mean == pytest.approx(sim.noise.bias, abs=0.05)  # perception_sigma 0.2 / sqrt(200)
    assert np.std(offsets, axis=0) == pytest.approx([0.2, 0.2], rel=0.25)


def test_scenario_start_pose_and_clearance():
    sim = VehicleSim(load_scenario("warehouse_aisle"), seed=0)
    gt = sim.ground_truth()
    assert (gt.x, gt.y, gt.psi) == (1.0, 0.0, 0.0)
    assert gt.min_clearance_m == pytest.approx(0.7)  # 1.0 - 0.3 to each shelving row


def test_readme_evaluator_example_runs():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "services" / "vehicle_sim" / "README.md").read_text()
    code = readme.split("```python\n", 1)[1].split("```", 1)[0]
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["truth"].sim_time_s == pytest.approx(10.0)
    assert scope["truth"].watchdog and not scope["truth"].collision


def test_the_vehicle_brakes_on_an_ebrake_edge_and_refuses_trajectories_planned_before_it():
    """The drive-by-wire e-brake input (services/vehicle_sim/node.py): a rising edge brakes at once, without a
    trajectory; while the flag stands only trajectories that saw the edge are taken; after it falls, any."""
    from common.schemas import EmergencyBrake, Header, InputRefs
    from services.vehicle_sim.node import SimNode

    sc = scenario(start=Start(x=0.0, y=0.0, psi=0.0, v=1.0))
    node = SimNode("v1", VehicleSim(sc, seed=0), 50.0)
    node.on_trajectory(msgspec.structs.replace(trajectory(1.0), inputs=InputRefs(ebrake_seq=-1)), 0.0)
    edge = EmergencyBrake(header=Header(vehicle="v1", seq=4, stamp_ns=0), active=True, reason="ped")
    assert node.on_ebrake(edge) and not node.on_ebrake(msgspec.structs.replace(edge, header=Header("v1", 5, 0)))
    speeds = []
    for k in range(1, 6):
        node.step(k, DT)
        speeds.append(node.sim.ground_truth().v)
    assert speeds == sorted(speeds, reverse=True) and speeds[-1] < 1.0  # braking with no trajectory at all
    stale = msgspec.structs.replace(trajectory(1.0), inputs=InputRefs(ebrake_seq=3))
    assert "before the e-brake edge" in node.on_trajectory(stale, 0.1)
    seen = msgspec.structs.replace(trajectory(0.0), inputs=InputRefs(ebrake_seq=5, emergency=True))
    assert node.on_trajectory(seen, 0.1) == ""
    node.on_ebrake(EmergencyBrake(header=Header(vehicle="v1", seq=6, stamp_ns=0), active=False))
    assert node.on_trajectory(stale, 0.2) == ""  # the flag fell: trajectories drive again


def _crossing_actor_run(x_cross: float, start_v: float, v_cmd: float, steps: int = 300) -> tuple[float, int]:
    """A pedestrian walks north along x = x_cross (from y = -4 to 4) while the AMR, at the origin facing east,
    holds v_cmd; (minimum clearance, collisions) over `steps` steps of 20 ms (6 s by default)."""
    ped = Actor(id="p", kind="pedestrian", radius_m=0.3, path=[[x_cross, -4.0], [x_cross, 4.0]], speed_mps=1.2)
    sim = VehicleSim(scenario(actors=[ped], start=Start(x=0.0, y=0.0, psi=0.0, v=start_v)), seed=0)
    closest = math.inf
    for i in range(1, steps + 1):
        if v_cmd:
            sim.apply_trajectory(trajectory(v_cmd), (i - 1) * 0.02)
        sim.step(0.02, i * 0.02)
        closest = min(closest, sim.ground_truth().min_clearance_m)
    return closest, sim.collision_count


def test_an_actor_waits_for_a_vehicle_at_rest_in_its_way():
    from services.vehicle_sim.actors import YIELD_GAP_M

    closest, hits = _crossing_actor_run(0.3, 0.0, 0.0)  # through its body; no command: the watchdog holds it
    assert hits == 0 and YIELD_GAP_M <= closest < YIELD_GAP_M + 1.2 * 0.02 + 1e-9  # one step short of the gap


def test_an_actor_waits_no_longer_than_its_bound_then_walks_on():
    from services.vehicle_sim.actors import YIELD_MAX_S

    # It reaches the gap after about 2.7 s; 2.7 + YIELD_MAX_S later it walks on into the stopped vehicle.
    _, hits = _crossing_actor_run(0.3, 0.0, 0.0, steps=int((3.0 + YIELD_MAX_S + 1.0) / 0.02))
    assert hits == 1


def test_a_moving_vehicle_gets_no_such_courtesy():
    closest, hits = _crossing_actor_run(1.2, 0.3, 0.3)  # creeping forward into a crossing ahead
    assert hits >= 1 and closest <= 0.0
