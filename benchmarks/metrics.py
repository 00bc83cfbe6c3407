"""A closed-loop run's figures, from its trace (ground truth, the planner's localization, events, timings).

`measure(trace, scenario)` -> `RunMetrics`. Definitions:

- outcome: `collision` if the true footprint ever touched an obstacle, else
  `completed` / `failed` (the mission manager's final state), else `timeout`;
- time_s: sim time at which the mission ended (or the time limit);
- path deviation: each truth sample (50 Hz) while a route was being driven,
  to the polyline of that route's dense global path (common/path_deviation.py,
  the definition the demo and the plot use too);
- final errors: where the vehicle came to rest (after the mission ended),
  against the last point of the route last driven (position, body heading),
  in two frames: the true rear axle (`final_position_error_m`, the planner's
  error plus the localization's) and the localization the planner saw, its
  `VehicleState` (`final_estimate_error_m`, the planner's own error); and the
  localization error at rest between them (`localization_error_m`, truth to
  estimate);
- false_completion: completion was declared while the planner's own estimate
  was farther from the goal than the context's `near_goal_zero_m`
  (`completion_estimate_error_m`) or its estimated speed above the context's
  `stopped_zero_mps` (the fuzzy sets' "not at all" edges): the planner
  contradicted what it saw. Localization error cannot make it so; the
  truth-frame error has its own criterion (`benchmarks/suite.py`);
- overshoot_m: the farthest the vehicle got past the goal along the goal's
  heading, once it had come within `near_goal_zero_m` of it;
- terminal_steer_reversals: sign changes of the true steering angle (beyond
  a deadband) over the last `TERMINAL_WINDOW_M` of travel (oscillation at the goal);
- planner cycle: wall time of the local planner's active cycles (this machine).
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from benchmarks.closed_loop import RunTrace
from common.scenario import Scenario
from common.path_deviation import distance_to_polyline, rms_and_max
from services.local_planner.core import load_params

TERMINAL_WINDOW_M = 3.0
STEER_DEADBAND_RAD = 0.02


class RunMetrics(msgspec.Struct, frozen=True):
    scenario: str
    planner: str
    seed: int
    outcome: str  # completed | failed | timeout | collision
    time_s: float
    collisions: int
    min_clearance_m: float
    rms_path_deviation_m: float | None  # None: no route was ever driven
    max_path_deviation_m: float | None
    final_position_error_m: float | None  # true rear axle to the goal at rest; None: no route (the plan failed)
    final_heading_error_rad: float | None
    final_estimate_error_m: float | None  # the planner's estimate to the goal at rest; None: no route
    localization_error_m: float | None  # true rear axle to the estimate at rest; None: no samples
    completion_estimate_error_m: float | None  # the estimate to the goal when completion was declared; None: not
    false_completion: bool
    ebrake_events: int
    planner_cycle_p99_ms: float
    planner_cycle_p50_ms: float
    overshoot_m: float | None
    terminal_steer_reversals: int
    distance_m: float
    final_speed_mps: float  # true speed at the end of the run (after the settle: 0 when it came to rest)
    reason: str  # the mission manager's last reason
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    routes: int = 1  # routes planned and driven: more than one after a replan
    threat: str = "baseline"  # the threat implementation (steerstack evaluate --threat)


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def outcome_of(trace: RunTrace) -> str:
    if trace.collisions > 0:
        return "collision"
    return {"COMPLETED": "completed", "FAILED": "failed"}.get(trace.mission_state, "timeout")


def deviations(trace: RunTrace) -> np.ndarray:
    """Distance of each driven truth sample to the route it was driving (all routes, in order)."""
    ids = np.asarray(trace.route_id)
    x, y = np.asarray(trace.x), np.asarray(trace.y)
    out = []
    for route_id, path in trace.paths.items():
        mask = ids == route_id
        if mask.any() and path.x:  # an empty path has no distance to offer
            out.append(distance_to_polyline(x[mask], y[mask], path.x, path.y))
    return np.concatenate(out) if out else np.empty(0)


def steer_reversals(delta: np.ndarray, deadband: float = STEER_DEADBAND_RAD) -> int:
    """Sign changes of delta, counting only excursions beyond +-deadband."""
    signs = np.sign(delta[np.abs(delta) > deadband])
    return int(np.count_nonzero(signs[1:] != signs[:-1])) if signs.size > 1 else 0


def measure(trace: RunTrace, scenario: Scenario) -> RunMetrics:
    ctx = load_params(scenario.vehicle_profile(), scenario.mission.final_context()).context
    x, y = np.asarray(trace.x), np.asarray(trace.y)
    ex, ey, ev = np.asarray(trace.est_x), np.asarray(trace.est_y), np.asarray(trace.est_v)
    if not x.size == ex.size == ey.size == ev.size:
        raise ValueError(f"trace has {x.size} truth samples but {ex.size} / {ey.size} / {ev.size} estimate samples "
                         "(est_x / est_y / est_v): one of each per sample")
    rms_dev, max_dev = rms_and_max(deviations(trace))
    path = trace.paths.get(trace.final_route_id)
    goal = None
    if path is not None:
        goal = (path.x[-1], path.y[-1], path.psi[-1])

    pos_err = head_err = overshoot = est_err = None
    loc_err = math.hypot(x[-1] - ex[-1], y[-1] - ey[-1]) if x.size else None
    if goal is not None and x.size:
        gx, gy, gpsi = goal
        pos_err = math.hypot(x[-1] - gx, y[-1] - gy)
        est_err = math.hypot(ex[-1] - gx, ey[-1] - gy)
        head_err = abs(wrap(trace.psi[-1] - gpsi))
        dist = np.hypot(x - gx, y - gy)
        near = np.nonzero(dist <= ctx.near_goal_zero_m)[0]
        if near.size:
            i0 = near[0]
            along = (x[i0:] - gx) * math.cos(gpsi) + (y[i0:] - gy) * math.sin(gpsi)
            overshoot = max(0.0, float(along.max()))

    false_completion, completion_err = False, None
    if trace.completion_sample is not None and goal is not None:
        i = trace.completion_sample  # what the planner saw in the cycle that completed
        completion_err = math.hypot(ex[i] - goal[0], ey[i] - goal[1])
        false_completion = bool(completion_err > ctx.near_goal_zero_m or abs(ev[i]) > ctx.stopped_zero_mps)

    step = np.hypot(np.diff(x), np.diff(y)) if x.size > 1 else np.empty(0)
    travelled = np.concatenate([[0.0], np.cumsum(step)]) if x.size else np.empty(0)
    terminal = travelled >= travelled[-1] - TERMINAL_WINDOW_M if x.size else np.zeros(0, bool)
    cycles_ms = np.asarray(trace.planner_cycle_ns, dtype=float) / 1e6
    return RunMetrics(
        scenario=trace.scenario,
        planner=trace.planner,
        seed=trace.seed,
        outcome=outcome_of(trace),
        time_s=round(trace.end_s, 3),
        collisions=trace.collisions,
        min_clearance_m=float(min(trace.clearance_m)) if trace.clearance_m else math.nan,
        rms_path_deviation_m=rms_dev,
        max_path_deviation_m=max_dev,
        final_position_error_m=pos_err,
        final_heading_error_rad=head_err,
        final_estimate_error_m=est_err,
        localization_error_m=loc_err,
        completion_estimate_error_m=completion_err,
        false_completion=false_completion,
        ebrake_events=trace.ebrake_events,
        planner_cycle_p99_ms=float(np.percentile(cycles_ms, 99)) if cycles_ms.size else 0.0,
        planner_cycle_p50_ms=float(np.percentile(cycles_ms, 50)) if cycles_ms.size else 0.0,
        overshoot_m=overshoot,
        terminal_steer_reversals=steer_reversals(np.asarray(trace.delta)[terminal]) if x.size else 0,
        distance_m=float(travelled[-1]) if x.size else 0.0,
        final_speed_mps=abs(float(trace.v[-1])) if trace.v else 0.0,
        reason=trace.mission_reason,
        sim_time_s=round(trace.sim_s, 3),
        wall_time_s=trace.wall_s,
        real_time_factor=trace.sim_s / trace.wall_s if trace.wall_s > 0 else math.inf,
        routes=len(trace.paths),
        threat=trace.threat,
    )
