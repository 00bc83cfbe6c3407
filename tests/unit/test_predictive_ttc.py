"""The predictive threat's severity, danger and e-brake along the predicted trajectories: a pedestrian
braking to a stop at the kerb raises no e-brake (the baseline's constant velocity does), one walking on
across raises it as the baseline does; the latch and its release are the baseline's."""

from __future__ import annotations

import msgspec

from common.scenario import load_scenario
from common.schemas import Header, Obstacle, PerceivedObstacles, VehicleState
from services.threat import registry

SCENARIO = load_scenario("construction_pedestrian")  # utility truck: front bumper 3.9 m ahead of the rear axle
# At 3 m/s the emergency distance is 3^2 / (2 * 4) + 3 * 0.5 + 0.5 = 3.125 m; the corridor's half-width 1.25 m.
STATE = VehicleState(header=Header(vehicle="v", seq=1, stamp_ns=0), x=0.0, y=0.0, psi=0.0, v=3.0, delta=0.0)
PED_X = 6.4  # 2.2 m of free travel from the bumper to the pedestrian's disk: inside the emergency distance
KERB_Y = -1.95  # where the kerb-stopper comes to rest: its disk (0.3 m) 0.4 m short of the corridor


def walk(decel_mps2: float, steps: int = 60):
    """A pedestrian walking north at 1.4 m/s from y = -6, braking at decel_mps2 from t = 1.5 s (0: not),
    perceived at 10 Hz: its (t, y) and each implementation's assessments."""
    models = {name: registry.from_scenario(name, SCENARIO) for name in ("baseline", "predictive")}
    states = {name: m.initial_state() for name, m in models.items()}
    y, v = -6.0, 1.4
    trace = []
    for i in range(steps):
        t_ns = i * 100_000_000
        ob = Obstacle(id="ped", kind="pedestrian", x=PED_X, y=y, radius_m=0.3, vx=0.0, vy=v)
        row = {"t": i * 0.1, "y": y}
        for name, model in models.items():
            mstate = model.observe(states[name], PerceivedObstacles(
                header=Header(vehicle="v", seq=i, stamp_ns=t_ns), obstacles=[ob]))
            row[name], states[name] = model.assess(mstate, STATE, [ob], t_ns)
        trace.append(row)
        if i >= 15 and decel_mps2 > 0.0:
            dv = min(decel_mps2 * 0.1, v)
            y, v = y + (v - dv / 2) * 0.1, v - dv
        else:
            y += v * 0.1
    return trace


def test_a_pedestrian_stopping_at_the_kerb_raises_no_ebrake():
    trace = walk(decel_mps2=0.5)  # 1.96 m of braking from y = -3.9: at rest at the kerb
    assert abs(trace[-1]["y"] - KERB_Y) < 0.05
    # Constant velocity puts it in the corridor 1.5 s on while it brakes: the baseline e-brakes for nothing.
    assert any(r["baseline"].emergency_raw for r in trace)
    assert not any(r["predictive"].emergency_raw or r["predictive"].emergency for r in trace)


def test_a_pedestrian_walking_on_across_raises_the_ebrake_as_the_baseline_does():
    trace = walk(decel_mps2=0.0, steps=40)
    first = {name: next(r["t"] for r in trace if r[name].emergency_raw) for name in ("baseline", "predictive")}
    assert first["predictive"] <= first["baseline"]
    hit = next(r for r in trace if r["predictive"].emergency_raw)
    assert hit["predictive"].obstacle_id == "ped" and hit["predictive"].danger and hit["predictive"].severity > 0.5
    assert "obstacle ped" in hit["predictive"].reason


def test_the_latch_releases_only_after_the_corridor_was_clear_for_release_clear_s():
    model = registry.from_scenario("predictive", SCENARIO)
    ahead = Obstacle(id="ped", kind="pedestrian", x=PED_X, y=0.0, radius_m=0.3)
    mstate = model.observe(model.initial_state(), PerceivedObstacles(
        header=Header(vehicle="v", seq=0, stamp_ns=0), obstacles=[ahead]))
    result, mstate = model.assess(mstate, STATE, [ahead], 0)
    assert result.emergency and result.emergency_raw and abs(result.forward_distance_m - 2.2) < 1e-9
    flags = []
    for i in range(1, 13):
        t_ns = i * 100_000_000
        mstate = model.observe(mstate, PerceivedObstacles(header=Header(vehicle="v", seq=i, stamp_ns=t_ns)))
        result, mstate = model.assess(mstate, STATE, [], t_ns)
        flags.append(result.emergency)
    # Clear from t = 0.1 s (a tentative track is not coasted): held until 1.1 s (release_clear_s = 1 s).
    assert flags == [True] * 10 + [False] * 2


def _assess_once(arrival_test: bool, y: float, vy: float, x: float):
    """One pedestrian at (x, y) walking north at vy, tracked for 1.2 s, assessed from STATE."""
    model = registry.from_scenario("predictive", SCENARIO)
    model.mp = msgspec.structs.replace(model.mp, arrival_test=arrival_test)
    mstate, result = model.initial_state(), None
    for i in range(13):
        t_ns = i * 100_000_000
        ob = Obstacle(id="ped", kind="pedestrian", x=x, y=y + vy * (i - 12) * 0.1, radius_m=0.3, vx=0.0, vy=vy)
        mstate = model.observe(mstate, PerceivedObstacles(header=Header(vehicle="v", seq=i, stamp_ns=t_ns),
                                                         obstacles=[ob]))
        result, mstate = model.assess(mstate, STATE, [ob], t_ns)
    return result


def test_a_pedestrian_leaving_the_corridor_before_the_vehicle_could_get_there_does_not_count():
    # 11 m of free travel: at 3 m/s (and full acceleration) the truck's front needs > 2.5 s to get there; the
    # pedestrian, already at the corridor's edge walking out at 1.5 m/s, is out (grown disk too) well before.
    far = _assess_once(arrival_test=True, y=0.9, vy=1.5, x=15.2)
    assert far.forward_distance_m is None and far.severity == 0.0 and not far.emergency_raw
    assert _assess_once(arrival_test=False, y=0.9, vy=1.5, x=15.2).forward_distance_m is not None
    # The same pedestrian 2.2 m ahead is met before it is out: it counts, and raises the e-brake.
    near = _assess_once(arrival_test=True, y=0.9, vy=1.5, x=PED_X)
    assert near.obstacle_id == "ped" and near.emergency_raw


def test_a_pedestrian_standing_in_the_corridor_counts_however_far():
    far = _assess_once(arrival_test=True, y=0.0, vy=0.0, x=15.2)
    assert far.obstacle_id == "ped" and abs(far.forward_distance_m - 11.0) < 0.05
