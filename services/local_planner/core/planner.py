"""The planning cycle: seven stages in sequence (paper I), as a pure function.

    Planner(params).step(state, inputs, cycle_time_ns) -> (PlanOutput, state')

`PlannerState` is the only thing carried between cycles (pointer, progress,
active direction, cusp hysteresis, completion latch). The `Planner` object
holds only derived, deterministic caches (footprint grid, prepared path,
workspace arrays), so the same inputs give bit-identical outputs. The stage
clock is injected and its readings are diagnostics only.
"""

from __future__ import annotations

import math
import time
from typing import Callable, NamedTuple

import msgspec
import numpy as np

from services.local_planner.core import kernels, route_kernels
from services.local_planner.core.blockage import Blockage, blockage_ahead, hold_corridor
from services.local_planner.core.candidates import candidate_rates, return_rate_bound, steering_rate_bound
from services.local_planner.core.completion import CompletionResult, evaluate_completion, is_behind, progress_metric
from services.local_planner.core.cost import Costs, evaluate_costs
from services.local_planner.core.footprint import Footprint, vehicle_footprint
from services.local_planner.core.frames import frames_valid, step_frames
from services.local_planner.core.inputs import PathIn, PlannerInputs, ThreatIn, TileIn, VehicleStateIn
from services.local_planner.core.longitudinal import (
    BrakingDecision,
    braking_zone,
    curvature_speed_limits,
    effective_distance,
    severity_modulation,
    pursuit_curvature,
    speed_profile,
    steering_settle_limit,
)
from services.local_planner.core.lookahead import LookaheadGoal, lookahead_distance, lookahead_goal
from services.local_planner.core.params import PlannerParams
from services.local_planner.core.path import PathError, PreparedPath, prepare_path
from services.local_planner.core.reference import Reference, arc_to_segment_end, projected_arc, reference_trajectory
from services.local_planner.core.tracking import advance_pointer, initial_pointer, lateral_deviation

# Reasons a cycle publishes a stop trajectory (the shell adds stale_* / no_sdf).
REASON_INACTIVE = "inactive"
REASON_NO_PATH = "no_path"
REASON_INVALID_PATH = "invalid_path"
REASON_NO_SDF = "no_sdf"
REASON_INVALID_SDF = "invalid_sdf"
REASON_NO_STATE = "no_state"
REASON_INVALID_STATE = "invalid_state"
REASON_EMERGENCY = "emergency_brake"
REASON_NO_FEASIBLE = "no_feasible_trajectory"
REASON_BLOCKED = "blocked"  # the route ahead is blocked within the corridor (core/blockage.py)
REASON_OFF_ROUTE = "off_route"  # at rest where its segment ends, out of reach of its end point (Planner._stranded)
REASON_COMPLETED = "completed"
REASON_STEER_AT_REST = "steer_at_rest"  # held at zero speed while it steers to the segment's curvature (XII-D)

CORRIDOR_SLACK_M = 0.05  # how much a vehicle outside the corridor may drift further while it steers back

replace = msgspec.structs.replace


class PlannerState(msgspec.Struct, frozen=True):
    """Everything carried between cycles (a frozen Struct: replacing a field each
    stage costs well under a microsecond, a dataclass replace several)."""

    route_id: str = ""
    revision: int = -1
    pointer: int = 0
    progress: float = 0.0  # rho_track, monotone (VIII-B)
    direction: int = 1  # active direction of travel
    cusp_cycles: int = 0  # consecutive cycles stopped at the cusp (hysteresis)
    # The steering has been brought to the active segment's curvature before moving off (or the vehicle was
    # already moving when the segment began); reset at a route start, a new revision and a cusp.
    settled: bool = False
    settle_since_ns: int = -1  # cycle time the steering at rest began (-1: not steering at rest)
    completed: bool = False
    cycles: int = 0


class TrajectoryOut(msgspec.Struct, frozen=True):
    """Points k = 1..N (point 0 is one step ahead of the state); t relative to the cycle [s]."""

    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    v: np.ndarray
    delta: np.ndarray
    t: np.ndarray
    source: str  # "optimizer" | "stop" | "ebrake"
    reason: str = ""


class CandidateTable(msgspec.Struct, frozen=True):
    rates: np.ndarray
    status: np.ndarray  # kernels.STATUS_*
    sum_e: np.ndarray
    c_max: np.ndarray
    i_max: np.ndarray
    costs: Costs
    # Rollout points of every candidate, (Nc, N+1), for display; None unless kept.
    x: np.ndarray | None = None
    y: np.ndarray | None = None


class Diagnostics(msgspec.Struct, frozen=True):
    stage_ns: tuple[int, ...] = (0,) * 7
    pointer: int = 0
    lateral_deviation_m: float = 0.0
    lookahead_m: float = 0.0
    goal: LookaheadGoal | None = None
    d_eff_m: float = 0.0
    zone: str = ""
    v_target_mps: float = 0.0
    u_max_radps: float = 0.0
    u_return_radps: float = 0.0  # the fan's return side (back toward straight), >= u_max_radps
    direction: int = 1
    n_steps: int = 0
    reference: Reference | None = None
    candidates: CandidateTable | None = None
    chosen: int = -1
    n_feasible: int = 0
    completion: CompletionResult | None = None
    progress: float = 0.0
    blockage: Blockage | None = None


class PlanOutput(msgspec.Struct, frozen=True):
    trajectory: TrajectoryOut
    diagnostics: Diagnostics = msgspec.field(default_factory=Diagnostics)


def hold_trajectory(state: VehicleStateIn | None, n_points: int, dt: float, source: str, reason: str,
                    delta_max: float) -> TrajectoryOut:
    """Zero velocity at the current pose, steering held (docs/paper-readings.md, stop and e-brake trajectories)."""
    x, y, psi, d = (0.0, 0.0, 0.0, 0.0) if state is None else (state.x, state.y, state.psi, state.delta)
    if not all(math.isfinite(a) for a in (x, y, psi, d)):
        x, y, psi, d = 0.0, 0.0, 0.0, 0.0
    d = min(max(d, -delta_max), delta_max)
    ones = np.ones(n_points)
    return TrajectoryOut(
        x * ones, y * ones, psi * ones, np.zeros(n_points), d * ones,
        dt * np.arange(1, n_points + 1, dtype=np.float64), source, reason,
    )


def steer_trajectory(state: VehicleStateIn, target: float, rate: float, min_points: int, max_points: int,
                     dt: float) -> TrajectoryOut:
    """Zero velocity at the current pose, the steering moving from the measured angle to `target` at `rate`
    and held there; long enough to get there (at least `min_points`, at most `max_points`)."""
    gap = target - state.delta
    n = min(max(min_points, math.ceil(abs(gap) / (rate * dt)) + 1), max_points)
    reach = rate * dt * np.arange(1, n + 1, dtype=np.float64)
    ones = np.ones(n)
    return TrajectoryOut(
        state.x * ones, state.y * ones, state.psi * ones, np.zeros(n), state.delta + np.clip(gap, -reach, reach),
        dt * np.arange(1, n + 1, dtype=np.float64), "stop", REASON_STEER_AT_REST,
    )


def emergency_trajectory(state: VehicleStateIn | None, params: PlannerParams) -> TrajectoryOut:
    """The e-brake bypass: no optimization, zero velocity at once (paper I)."""
    o = params.optimizer
    return hold_trajectory(state, o.stop_points, o.dt_s, "ebrake", REASON_EMERGENCY, params.vehicle.max_steer_rad)


def tile_reach(tile: TileIn, x: float, y: float, fp: Footprint) -> float:
    """How far the rear axle can travel in any direction with the whole footprint on the tile [m].

    Cells off the tile count as 1.0 (unknown is not free), so a rollout longer
    than this is discarded whatever the world holds: the lookahead is capped
    here (a 20 m tile cannot carry a 10 m rollout of a 2.4 m cart from its
    centre), instead of every long candidate failing the hard cut.
    """
    rows, cols = tile.data.shape
    half_w, half_h = cols * tile.resolution_m / 2.0, rows * tile.resolution_m / 2.0
    to_edge = min(tile.center_x + half_w - x, x - (tile.center_x - half_w),
                  tile.center_y + half_h - y, y - (tile.center_y - half_h))
    body = fp.radius + math.hypot(fp.cx, fp.cy)  # farthest footprint sample from the rear axle
    return to_edge - body - tile.resolution_m


class _Workspace:
    """Preallocated kernel outputs and the sweep index's buffers, grown on demand (no effect on results).

    Flat buffers viewed as C-contiguous (Nc, N+1) arrays: a strided view
    would be a new numba type and compile inside a cycle.
    """

    def __init__(self) -> None:
        self._cap = (0, 0)
        self._views_of = (0, 0)
        self._index_of: tuple = ()
        self._zero_frames = np.zeros(0, np.int64)

    def views(self, n_c: int, n_pts: int):
        """(x, y, psi, delta, cos psi, sin psi) as (Nc, N+1) arrays, (sum_e, c_max, c_obs, i_max, status) as (Nc,)."""
        if self._views_of != (n_c, n_pts):
            if self._cap[0] < n_c or self._cap[1] < n_c * n_pts:
                self._cap = (max(n_c, self._cap[0]), max(n_c * n_pts, self._cap[1]))
                self._traj = [np.empty(self._cap[1]) for _ in range(6)]
                self._vec = ([np.empty(self._cap[0]) for _ in range(3)]
                             + [np.empty(self._cap[0], np.int64) for _ in range(2)])
            self._views = ([b[: n_c * n_pts].reshape(n_c, n_pts) for b in self._traj], [b[:n_c] for b in self._vec])
            self._views_of = (n_c, n_pts)
        return self._views

    def index(self, stack: np.ndarray, levels: int) -> kernels.TileIndex:
        """The sweep index's buffers for a (frames, rows, cols) stack, unbuilt (`kernels.index_region` builds
        them); kept from cycle to cycle while the stack's shape and the levels stay."""
        key = (stack.shape, levels)
        if self._index_of != key:
            self._index_of = key
            self._index = kernels.empty_index(stack, levels)
        return self._index._replace(tiles=stack)

    def zero_frames(self, n_steps: int) -> np.ndarray:
        """(n_steps,) int64 zeros: every step of a one-frame tile reads frame 0 (never written to)."""
        if self._zero_frames.shape[0] < n_steps:
            self._zero_frames = np.zeros(n_steps, np.int64)
        return self._zero_frames[:n_steps]


class _Rollouts(NamedTuple):
    """Stage 5's candidates, for stage 6: (Nc, N+1) rollouts and (Nc,) vectors are workspace views."""

    u_max: float
    u_return: float  # the bound of the fan's side that steers back toward straight
    rates: np.ndarray
    v_signed: np.ndarray  # shared speed profile, signed by the direction of travel
    n_steps: int
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    delta: np.ndarray
    cos: np.ndarray  # cos and sin of psi, for the sweep
    sin: np.ndarray
    sum_e: np.ndarray
    # Filled by stage 6's sweep.
    c_max: np.ndarray
    c_obs: np.ndarray
    i_max: np.ndarray
    status: np.ndarray


class Planner:
    def __init__(self, params: PlannerParams, *, keep_rollouts: bool = False, warm: bool = True) -> None:
        self.params = params
        self.keep_rollouts = keep_rollouts
        self._footprints: dict[float, Footprint] = {}
        self._prepared: tuple[PathIn, PreparedPath, np.ndarray] | None = None
        self._ws = _Workspace()
        if warm:
            kernels.warm_up()  # no compilation ever happens inside a cycle
            route_kernels.warm_up()

    # -- helpers -----------------------------------------------------------
    def footprint(self, resolution_m: float) -> Footprint:
        fp = self._footprints.get(resolution_m)
        if fp is None:
            fp = self._footprints[resolution_m] = vehicle_footprint(self.params.vehicle, resolution_m,
                                                                    self.params.context.footprint_padding_m)
        return fp

    def prepared(self, path: PathIn) -> tuple[PreparedPath, np.ndarray]:
        """The prepared path and its curvature speed limits (V-A), derived once per path:
        both depend only on the path and the parameters, so recomputing them each cycle
        (the paper's "in place every cycle") would give the same numbers."""
        if self._prepared is None or self._prepared[0] is not path:
            p, ctx = self.params, self.params.context
            pp = prepare_path(path)
            limits = curvature_speed_limits(path.v_max, path.kappa, path.direction, p.v_cap_forward, p.v_cap_reverse,
                                            ctx.v_min_mps, ctx.curvature_alpha)
            self._prepared = (path, pp, limits)
        return self._prepared[1], self._prepared[2]

    def _stop(self, state: VehicleStateIn | None, st: PlannerState, reason: str, source: str = "stop",
              diag: Diagnostics | None = None) -> tuple[PlanOutput, PlannerState]:
        o = self.params.optimizer
        traj = hold_trajectory(state, o.stop_points, o.dt_s, source, reason, self.params.vehicle.max_steer_rad)
        return PlanOutput(traj, diag or Diagnostics(progress=st.progress, pointer=st.pointer)), st

    # -- the cycle -----------------------------------------------------------
    def step(self, st: PlannerState, inp: PlannerInputs, cycle_time_ns: int = 0,
             clock: Callable[[], int] = time.perf_counter_ns) -> tuple[PlanOutput, PlannerState]:
        """One cycle: input checks, then the seven stages, each timed by `clock` (diagnostics only)."""
        s = inp.state
        st = replace(st, cycles=st.cycles + 1)
        if not inp.active:
            return self._stop(s, st, REASON_INACTIVE)
        fault = self._input_fault(inp)
        if fault:
            # With the emergency flag up the e-brake is the reason reported (the
            # mission manager reacts to it); the trajectory is zero velocity either way.
            if inp.emergency:
                return self._stop(s, st, REASON_EMERGENCY, "ebrake")
            return self._stop(s, st, fault)
        pp, limits = self.prepared(inp.path)  # cached by the check
        tile = inp.tile

        t0 = clock()
        st = self._follow_route(pp, inp.path, st, s)
        if st.completed:
            return self._stop(s, st, REASON_COMPLETED)
        st, lat = self._track(pp, st, s)
        ptr, direction = st.pointer, st.direction
        travel = s.psi + (math.pi if direction < 0 else 0.0)
        speed = s.v * direction  # speed along the active direction
        t1 = clock()
        index = self._tile_index(tile)
        blockage = blockage_ahead(pp, ptr, s.x, s.y, tile, index, self.footprint(tile.resolution_m),
                                  self.params.context.corridor_half_width_m, self._blockage_horizon(s.v))
        L, goal = self._lookahead(pp, limits, tile, s, ptr, travel, blockage)
        t2 = clock()
        d_eff, decision = self._braking(pp, ptr, speed, s, direction, travel, goal, inp.threat, blockage)
        t3 = clock()

        progress = progress_metric(st.progress, pp.total_arc - float(pp.s[ptr]), pp.total_arc, ptr, pp.n)
        st = replace(st, progress=progress)
        diag = dict(pointer=ptr, lateral_deviation_m=lat, lookahead_m=L, goal=goal, d_eff_m=d_eff,
                    zone=decision.zone, v_target_mps=decision.v_goal, direction=direction, progress=progress,
                    blockage=blockage)

        if inp.emergency:  # skip stages 4-5 (and 6): zero velocity at once
            t6 = clock()
            completion, st = self._completion(pp, st, s, goal, travel)
            t7 = clock()
            stage_ns = (t1 - t0, t2 - t1, t3 - t2, 0, 0, 0, t7 - t6)
            traj = emergency_trajectory(s, self.params)
            return PlanOutput(traj, Diagnostics(stage_ns=stage_ns, completion=completion, **diag)), st

        st, steer = self._steer_at_rest(pp, st, s, ptr, direction, d_eff, cycle_time_ns)
        if steer is not None:  # stages 4-6 skipped: the speed is held at zero while the steering turns
            t6 = clock()
            completion, st = self._completion(pp, st, s, goal, travel)
            t7 = clock()
            diag.update(v_target_mps=0.0)
            stage_ns = (t1 - t0, t2 - t1, t3 - t2, 0, 0, 0, t7 - t6)
            return PlanOutput(steer, Diagnostics(stage_ns=stage_ns, completion=completion, **diag)), st

        v_along, ref = self._reference(pp, s, ptr, speed, decision, L)
        t4 = clock()
        ro = self._rollouts(s, direction, speed, d_eff, v_along, ref)
        t5 = clock()
        table, traj = self._select(ro, ref, tile, index, goal, L, d_eff)
        t6 = clock()
        completion, st = self._completion(pp, st, s, goal, travel)
        t7 = clock()
        k = table.costs.chosen
        diagnostics = Diagnostics(
            stage_ns=(t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5, t7 - t6), u_max_radps=ro.u_max,
            u_return_radps=ro.u_return,
            n_steps=ro.n_steps, reference=ref, candidates=table, chosen=k,
            n_feasible=int(np.count_nonzero(table.costs.feasible)), completion=completion, **diag,
        )
        if st.completed:
            return self._stop(s, st, REASON_COMPLETED, diag=diagnostics)
        if k < 0:
            # Nothing feasible: the route is blocked if a blockage ahead is why, else the candidates simply
            # all hit something (the mission replans either way, after its wait).
            return self._stop(s, st, REASON_BLOCKED if blockage else REASON_NO_FEASIBLE, diag=diagnostics)
        if blockage is not None and d_eff <= 0.0 and abs(s.v) <= self.params.context.direction_stop_speed_mps:
            return self._stop(s, st, REASON_BLOCKED, diag=diagnostics)  # at rest before the blockage
        if self._stranded(pp, st.pointer, s):
            return self._stop(s, st, REASON_OFF_ROUTE, diag=diagnostics)
        return PlanOutput(traj, diagnostics), st

    def _stranded(self, pp: PreparedPath, ptr: int, s: VehicleStateIn) -> bool:
        """At rest where its segment ends along the route, but too far from the segment's end point for the
        completion (final segment) or the direction switch (cusp: position or heading) ever to accept it:
        d_eff stays <= 0, so without a replan the vehicle would wait there for good (seen after a truck swung
        4 m wide, and after an AMR cut a reverse arc and stood 0.9 rad across its cusp)."""
        ctx = self.params.context
        end = int(pp.seg_end[ptr])
        final = end == pp.last
        if abs(s.v) > ctx.direction_stop_speed_mps:
            return False
        if not final:  # a cusp not reached in position and heading, braked for as `_braking` measures it
            return arc_to_segment_end(pp, ptr, s.x, s.y) - ctx.cusp_margin_m <= 0.0 and not self._at_cusp(pp, end, s)
        if float(pp.s[end] - pp.s[ptr]) - ctx.stop_margin_m > 0.0:
            return False
        # Final: at near_goal_zero_m the near-goal membership is 0, so no completion rule can fire at rest.
        return math.hypot(float(pp.path.x[end]) - s.x, float(pp.path.y[end]) - s.y) >= ctx.near_goal_zero_m

    # -- before the stages ------------------------------------------------------
    def _input_fault(self, inp: PlannerInputs) -> str:
        """The stop reason when the optimizer cannot run on these inputs, '' when it can."""
        s = inp.state
        if s is None:
            return REASON_NO_STATE
        if not all(math.isfinite(a) for a in (s.x, s.y, s.psi, s.v, s.delta)):
            return REASON_INVALID_STATE
        if inp.path is None:
            return REASON_NO_PATH
        try:
            self.prepared(inp.path)
        except PathError:
            return REASON_INVALID_PATH
        if inp.unavailable:
            return inp.unavailable
        tile = inp.tile
        if tile is None:
            return REASON_NO_SDF
        if (tile.data.ndim != 2 or tile.data.dtype != np.float32 or not tile.resolution_m > 0.0
                or not math.isfinite(tile.center_x) or not math.isfinite(tile.center_y) or not frames_valid(tile)):
            return REASON_INVALID_SDF
        return ""

    def _follow_route(self, pp: PreparedPath, path: PathIn, st: PlannerState, s: VehicleStateIn) -> PlannerState:
        """New route: fresh state; new revision of the route: re-find the pointer, keep progress."""
        if path.route_id != st.route_id:
            direction = int(path.direction[0])
            ptr = initial_pointer(pp, s.x, s.y, s.psi + (math.pi if direction < 0 else 0.0))
            return PlannerState(route_id=path.route_id, revision=path.revision, pointer=ptr,
                                direction=int(path.direction[ptr]), cycles=st.cycles)
        if path.revision != st.revision:
            ptr = initial_pointer(pp, s.x, s.y, s.psi + (math.pi if st.direction < 0 else 0.0))
            return replace(st, revision=path.revision, pointer=ptr, direction=int(path.direction[ptr]), cusp_cycles=0,
                           settled=False, settle_since_ns=-1)
        return st

    # -- the stages ---------------------------------------------------------------
    def _track(self, pp: PreparedPath, st: PlannerState, s: VehicleStateIn) -> tuple[PlannerState, float]:
        """Stage 1: nearest point (monotone, within the active segment), cusp switch, lateral deviation."""
        ptr = advance_pointer(pp, st.pointer, s.x, s.y)
        st = self._direction_switch(pp, replace(st, pointer=ptr), s)
        return st, lateral_deviation(pp, st.pointer, s.x, s.y)

    def _lookahead(self, pp: PreparedPath, limits: np.ndarray, tile: TileIn, s: VehicleStateIn, ptr: int,
                   travel: float, blockage: Blockage | None) -> tuple[float, LookaheadGoal]:
        """Stage 2: lookahead distance and goal node (on the curvature-updated limits, V-A).

        Capped by what the tile can show, by the cusp the active segment ends in (on the last segment: the
        route's end plus the stop margin) and by a blockage of the route: no rollout is planned past the point
        the vehicle must stop at (the stop margin short of it)."""
        ctx = self.params.context
        L = lookahead_distance(s.v, ctx.t_predict_s, ctx.lookahead_factor, ctx.lookahead_min_m, ctx.lookahead_max_m)
        fp = self.footprint(tile.resolution_m)
        reach = tile_reach(tile, s.x, s.y, fp)
        if int(pp.seg_end[ptr]) != pp.last:
            # Never past a cusp: beyond it the route goes the other way, and a goal and rollouts reaching for
            # it cut a short arc before the cusp as a chord (docs/paper-readings.md, XII-D).
            reach = min(reach, arc_to_segment_end(pp, ptr, s.x, s.y))
        else:
            # Nor much past the route's end: the vehicle stops there, and a lookahead_min_m rollout from a goal
            # backed up to a wall (a bay, a dock) reaches into the wall, which makes every candidate infeasible
            # short of the goal. The stop margin beyond the end keeps the approach's speed and completion as
            # they were (docs/paper-readings.md, Stage 2).
            reach = min(reach, arc_to_segment_end(pp, ptr, s.x, s.y) + ctx.stop_margin_m)
        if blockage is not None:
            reach = min(reach, blockage.distance_m - ctx.stop_margin_m)
        # At least one cell: a vehicle at the tile's rim (or at its stop) still gets a (short) rollout.
        L = min(L, max(reach, tile.resolution_m))
        return L, lookahead_goal(pp, limits, ptr, s.x, s.y, travel, L, ctx.forward_half_angle_rad)

    def _blockage_horizon(self, v: float) -> float:
        """How far ahead a blockage matters [m]: the longest rollout this speed gets, plus the distance to come
        to rest comfortably and the stop margin (a blockage farther away changes nothing this cycle)."""
        ctx, veh = self.params.context, self.params.vehicle
        L = lookahead_distance(v, ctx.t_predict_s, ctx.lookahead_factor, ctx.lookahead_min_m, ctx.lookahead_max_m)
        return L + v * v / (2.0 * veh.comfort_decel_mps2) + ctx.reaction_time_s * abs(v) + ctx.stop_margin_m

    def _corridor_steps(self, speed: float, n_horizon: int) -> int:
        """Rollout steps the corridor is held over: as long as the vehicle, at this speed, could not yet have
        come to rest comfortably (plus the reaction time), at least half a second, at most the reference's
        horizon. Past that the next cycles can still brake it inside; holding the whole horizon instead
        made a truck drifting 16 deg off its route at 2.5 m/s stop hard in a turn (no candidate could be
        back inside within 3 s), which is worse than steering back."""
        ctx, veh, dt = self.params.context, self.params.vehicle, self.params.optimizer.dt_s
        t_s = speed / veh.comfort_decel_mps2 + ctx.reaction_time_s
        return int(min(n_horizon, max(math.ceil(t_s / dt), math.ceil(0.5 / dt))))

    def _tile_index(self, tile: TileIn) -> kernels.TileIndex:
        """The buffers of the tile as the sweep reads it (its frames, their range maxima and free-cell integrals),
        unbuilt: the blockage search builds frame 0 over the window its route poses reach (it reads the tile as
        it is now), stage 6 the frames its steps read over the window its rollouts reach (`_select`)."""
        stack = kernels.as_stack(np.ascontiguousarray(tile.data)) if tile.frames is None else tile.frames
        return self._ws.index(stack, self.footprint(tile.resolution_m).levels)

    def _braking(self, pp: PreparedPath, ptr: int, speed: float, s: VehicleStateIn, direction: int, travel: float,
                 goal: LookaheadGoal, threat: ThreatIn, blockage: Blockage | None) -> tuple[float, BrakingDecision]:
        """Stage 3: d_eff (to the path end or the cusp, a blockage of the route ahead, a danger obstacle),
        three-zone braking, the steering-settle limit, severity modulation."""
        ctx, veh = self.params.context, self.params.vehicle
        seg_end = int(pp.seg_end[ptr])
        final = seg_end == pp.last
        # To a cusp from the vehicle's projection: from the pointer's waypoint the vehicle stopped up to half a
        # waypoint spacing short of it and began the next segment off its start.
        d_arc = float(pp.s[seg_end] - pp.s[ptr]) if final else arc_to_segment_end(pp, ptr, s.x, s.y)
        d_eff = effective_distance(d_arc, ctx.stop_margin_m if final else ctx.cusp_margin_m, ctx.reaction_time_s,
                                   speed, threat.danger, threat.forward_distance_m, ctx.danger_clearance_m,
                                   blockage.distance_m if blockage is not None else None, ctx.stop_margin_m)
        u0, v_top = self._steer_rate_at_rest(direction)
        delta_now = min(max(s.delta, -veh.max_steer_rad), veh.max_steer_rad)
        # Two curvatures the steering must reach (as steering curvatures): the pursuit arc's, to get back to the
        # goal, and the path's where the vehicle is, to follow it there. Leaving a corner at full lock the
        # first asks for full lock too; the second is the unwinding already due, at whatever speed is reached.
        v_settle = min(
            steering_settle_limit(delta_now, direction * kappa, veh.wheelbase_m, veh.max_steer_rad, u0, u0, v_top,
                                  veh.steer_lag_s, ctx.steer_settle_heading_rad)
            for kappa in (pursuit_curvature(s.x, s.y, travel, goal.x, goal.y), float(pp.path.kappa[ptr]))
        )
        v_goal = min(goal.v_target, max(v_settle, ctx.v_min_mps))
        v_path = severity_modulation(v_goal, threat.severity, ctx.v_min_mps, ctx.severity_gain)
        return d_eff, braking_zone(d_eff, speed, veh.hard_decel_mps2, veh.comfort_decel_mps2, veh.max_accel_mps2,
                                   v_path, self.params.optimizer.dt_s)

    def segment_steering(self, pp: PreparedPath, ptr: int, s: VehicleStateIn, direction: int) -> float:
        """The steering angle of the active segment's curvature at the vehicle's projection [rad]: the path's
        kappa is the body heading's change per metre travelled, so in reverse it is steered with the opposite
        sign (tan delta = direction wheelbase kappa), clamped to the limit."""
        veh = self.params.vehicle
        start, end = int(pp.seg_start[ptr]), int(pp.seg_end[ptr])
        kappa = float(np.interp(projected_arc(pp, ptr, s.x, s.y), pp.s[start:end + 1], pp.path.kappa[start:end + 1]))
        return min(max(math.atan(direction * veh.wheelbase_m * kappa), -veh.max_steer_rad), veh.max_steer_rad)

    def _steer_at_rest(self, pp: PreparedPath, st: PlannerState, s: VehicleStateIn, ptr: int, direction: int,
                       d_eff: float, cycle_time_ns: int) -> tuple[PlannerState, TrajectoryOut | None]:
        """Before moving off on a segment (route start, new revision, after a cusp) the vehicle at rest steers
        to the segment's curvature first, its speed held at zero, until the angle is within
        `steer_rest_tolerance_rad` (docs/paper-readings.md, XII-D: steering at rest). Returns the state and
        the trajectory to publish, None when the cycle plans on: settled, already moving, nowhere to go
        (d_eff <= 0: the holds of the stop point speak), the context forbids it (`steer_at_rest`), or the
        steering did not get there in the time a full swing takes (the cycle then plans from where it is)."""
        ctx, veh, opt = self.params.context, self.params.vehicle, self.params.optimizer
        if st.settled:
            return st, None
        # Moving is judged once, when the segment begins: later a noisy speed estimate of a vehicle held at
        # rest must not end the steering early (a tractor's 0.02 m/s speed noise did).
        if not ctx.steer_at_rest or (st.settle_since_ns < 0 and abs(s.v) > ctx.direction_stop_speed_mps):
            return replace(st, settled=True, settle_since_ns=-1), None
        if d_eff <= 0.0:
            return st, None
        delta0 = min(max(s.delta, -veh.max_steer_rad), veh.max_steer_rad)
        target = self.segment_steering(pp, ptr, s, direction)
        since = st.settle_since_ns if st.settle_since_ns >= 0 else cycle_time_ns
        # At rest the full actuator rate is safe (the reverse factor of XII-D 4 ii is for steering on the move).
        rate = veh.max_steer_rate_radps
        give_up_s = 2.0 * veh.max_steer_rad / rate + 4.0 * veh.steer_lag_s + 1.0
        if abs(target - delta0) <= ctx.steer_rest_tolerance_rad or (cycle_time_ns - since) * 1e-9 > give_up_s:
            return replace(st, settled=True, settle_since_ns=-1), None
        traj = steer_trajectory(s, target, rate, opt.stop_points, opt.max_steps, opt.dt_s)
        return replace(st, settle_since_ns=since), traj

    def _steer_rate_at_rest(self, direction: int) -> tuple[float, float]:
        """u_0 of IV-B in the direction of travel and the vehicle's top speed in it (the speed taper's v_max)."""
        ctx, veh = self.params.context, self.params.vehicle
        u0 = veh.max_steer_rate_radps * (1.0 if direction > 0 else ctx.reverse_steer_rate_factor)
        return u0, veh.max_speed_mps if direction > 0 else max(veh.max_reverse_speed_mps, 1e-6)

    def _reference(self, pp: PreparedPath, s: VehicleStateIn, ptr: int, speed: float, decision: BrakingDecision,
                   L: float) -> tuple[np.ndarray, Reference]:
        """Stage 4: the shared speed profile (along the direction of travel) and the kinematic reference on it."""
        ctx, opt, veh = self.params.context, self.params.optimizer, self.params.vehicle
        v_along = speed_profile(speed, decision, opt.dt_s, L, opt.max_steps)
        ref = reference_trajectory(pp, ptr, s.x, s.y, np.abs(v_along), opt.dt_s, ctx.t_predict_s, L, veh.wheelbase_m)
        return v_along, ref

    def _rollouts(self, s: VehicleStateIn, direction: int, speed: float, d_eff: float, v_along: np.ndarray,
                  ref: Reference) -> _Rollouts:
        """Stage 5: adaptive bound, cubic shaping, Ackermann rollouts with inline deviation."""
        ctx, opt, veh = self.params.context, self.params.optimizer, self.params.vehicle
        n_steps = v_along.shape[0] - 1
        u0, v_max_dir = self._steer_rate_at_rest(direction)
        u_max = steering_rate_bound(speed, v_max_dir, u0, d_eff, opt.u_min_radps, opt.prox_taper_m)
        delta0 = min(max(s.delta, -veh.max_steer_rad), veh.max_steer_rad)
        u_rest = steering_rate_bound(0.0, v_max_dir, u0, d_eff, opt.u_min_radps, opt.prox_taper_m)
        u_return = return_rate_bound(u_max, u_rest, delta0, opt.dt_s)
        rates = candidate_rates(u_max, u_return, delta0, opt.n_candidates, opt.shaping_eps)
        v_signed = np.ascontiguousarray(v_along * direction)
        n_c = rates.shape[0]
        (tx, ty, tpsi, tdelta, tc, ts), (sum_e, c_max, c_obs, i_max, status) = self._ws.views(n_c, n_steps + 1)
        kernels.rollout_candidates(float(s.x), float(s.y), float(s.psi), float(delta0), rates, v_signed, n_steps,
                                   opt.dt_s, veh.wheelbase_m, veh.max_steer_rad, ref.x, ref.y, ref.n_horizon + 1,
                                   tx, ty, tpsi, tdelta, tc, ts, sum_e)
        return _Rollouts(u_max, u_return, rates, v_signed, n_steps, tx, ty, tpsi, tdelta, tc, ts, sum_e, c_max, c_obs,
                         i_max, status)

    def _select(self, ro: _Rollouts, ref: Reference, tile: TileIn, index: kernels.TileIndex, goal: LookaheadGoal,
                L: float, d_eff: float) -> tuple[CandidateTable, TrajectoryOut | None]:
        """Stage 6: footprint SDF sweep (each point in its own frame of a time-indexed tile), hard cut, route
        corridor, cost terms, adaptive weights, choice.

        The trajectory is None when no candidate is feasible."""
        ctx, opt = self.params.context, self.params.optimizer
        fp = self.footprint(tile.resolution_m)
        n_steps, tx, ty, tpsi = ro.n_steps, ro.x, ro.y, ro.psi
        cx, cy, res = float(tile.center_x), float(tile.center_y), float(tile.resolution_m)
        if tile.frames is None:
            frame_of, n_frames = self._ws.zero_frames(n_steps), 1
        else:
            frame_of = step_frames(tile, n_steps, opt.dt_s)
            n_frames = int(frame_of.max(initial=0)) + 1
        # The frames the steps read, over the window the rollouts' bodies reach.
        kernels.index_region(index.tiles, 0, n_frames, tx, ty, ro.cos, ro.sin, fp.x, fp.y, fp.reach, cx, cy, res,
                             index.sat, index.row_max, index.col_max, index.box)
        kernels.sweep_candidates(tx, ty, ro.cos, ro.sin, n_steps, *index, frame_of, cx, cy, res, fp.x, fp.y, fp.cx,
                                 fp.cy, fp.radius, bool(opt.sdf_shortcut), float(opt.peak_threshold), 1, ro.c_max,
                                 ro.i_max, ro.c_obs, ro.status)
        # The corridor: a vehicle already outside it (a detour's end, a localization jump) may keep its
        # deviation, never grow it, so it can always steer back; it never empties the candidates by itself.
        n_check = self._corridor_steps(abs(float(ro.v_signed[0])), ref.n_horizon)
        hold_corridor(tx, ty, ref.x, ref.y, n_check, ctx.corridor_half_width_m, CORRIDOR_SLACK_M, ro.status)
        feasible = ro.status == kernels.STATUS_FEASIBLE
        costs = evaluate_costs(tx[:, n_steps], ty[:, n_steps], tpsi[:, n_steps], ro.sum_e, ref.n_horizon + 1, ro.c_obs,
                               feasible, goal.x, goal.y, goal.psi, L, d_eff, ctx.d_threshold_m,
                               ctx.w_goal, ctx.w_heading, ctx.w_path, ctx.w_obs)
        table = CandidateTable(
            rates=ro.rates, status=ro.status.copy(), sum_e=ro.sum_e.copy(), c_max=ro.c_max.copy(),
            i_max=ro.i_max.copy(), costs=costs, x=tx.copy() if self.keep_rollouts else None,
            y=ty.copy() if self.keep_rollouts else None,
        )
        k = costs.chosen
        if k < 0:
            return table, None
        traj = TrajectoryOut(
            tx[k, 1:].copy(), ty[k, 1:].copy(), tpsi[k, 1:].copy(), ro.v_signed[1:].copy(), ro.delta[k, 1:].copy(),
            opt.dt_s * np.arange(1, n_steps + 1, dtype=np.float64), "optimizer", "",
        )
        return table, traj

    # -- pieces of stages 1 and 7 that touch the state ------------------------
    def _at_cusp(self, pp: PreparedPath, end: int, s: VehicleStateIn) -> bool:
        """At the cusp `end` in position (cusp_tolerance_m) and in body heading (cusp_heading_tolerance_rad):
        where the next segment starts as planned (docs/paper-readings.md, XII-D)."""
        ctx, p = self.params.context, pp.path
        dpsi = s.psi - float(p.psi[end])
        return (math.hypot(float(p.x[end]) - s.x, float(p.y[end]) - s.y) <= ctx.cusp_tolerance_m
                and abs(math.atan2(math.sin(dpsi), math.cos(dpsi))) <= ctx.cusp_heading_tolerance_rad)

    def _direction_switch(self, pp: PreparedPath, st: PlannerState, s: VehicleStateIn) -> PlannerState:
        """XII-D hysteresis: switch to the next segment only after the vehicle has been stopped at the cusp
        (position and heading: `_at_cusp`) for direction_hysteresis_cycles cycles."""
        ctx = self.params.context
        end = int(pp.seg_end[st.pointer])
        if end == pp.last:
            return replace(st, cusp_cycles=0)
        p = pp.path
        stopped = abs(s.v) <= ctx.direction_stop_speed_mps
        if not (stopped and self._at_cusp(pp, end, s)):
            return replace(st, cusp_cycles=0)
        if st.cusp_cycles + 1 < ctx.direction_hysteresis_cycles:
            return replace(st, cusp_cycles=st.cusp_cycles + 1)
        nxt = end + 1
        return replace(st, pointer=nxt, direction=int(p.direction[nxt]), cusp_cycles=0, settled=False,
                       settle_since_ns=-1)

    def _completion(self, pp: PreparedPath, st: PlannerState, s: VehicleStateIn, goal: LookaheadGoal,
                    travel: float) -> tuple[CompletionResult, PlannerState]:
        p = pp.path
        gx, gy = float(p.x[-1]), float(p.y[-1])
        # Overshoot is only meaningful once the route is covered: a vehicle that has
        # swung wide, mid-route, can have both points "behind" it (seen on a headland turn).
        passed = (pp.is_final_segment(st.pointer) and st.progress >= self.params.context.progress_full
                  and is_behind(gx, gy, s.x, s.y, travel) and is_behind(goal.x, goal.y, s.x, s.y, travel))
        result = evaluate_completion(math.hypot(gx - s.x, gy - s.y), s.v, st.progress, passed, self.params.context)
        if result.completed:
            st = replace(st, completed=True)
        return result, st
