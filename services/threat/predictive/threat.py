"""The `predictive` threat implementation: tracked obstacles, learned motion, time-indexed occupancy.

Per perception message `observe` folds the obstacles into the tracks
(tracker.py). At a cycle (`now_ns`) every obstacle to be reckoned with gets a
predicted trajectory, position (x, y), velocity and 1-sigma error at any
time after `now_ns`:

- a perceived obstacle (in `obstacles`) that a confirmed track took in the
  latest message: the track's filtered state at its update, moved on by the
  motion model (motion.py: a learned residual over constant velocity, or
  constant velocity where the model is not confident), sigma the held-out
  tracks' error per unit speed times the track's speed (a standing obstacle's
  disk does not grow);
- a confirmed track missed by the latest message for at most `max_coast_s`:
  the same, from its last update (it survives dropouts of a few frames);
- any other perceived obstacle (new: its track is still tentative, or never
  observed): constant velocity from where it is, the baseline's reading.

The SDF (`sdf`): frame k (k = 0 .. frames - 1) is the baseline's tile builder
(services/threat/core/kernels.build_tile_into: the static crop, then disks)
with each obstacle's disk at now + k frame_step_s, radius grown to
radius + min(growth_sigmas sigma, max_growth_m).

The assessment (`assess`): the baseline's corridor test (kernels.corridor_disks)
of each obstacle at now + j PREDICTION_STEP_S, j = 0 .. prediction_s / 0.25, on
its predicted trajectory (velocity: the trajectory's there), radius grown by
min(ebrake_sigmas sigma, max_growth_m) (0 by default: the e-brake reads the
mean prediction, the planner's tile the grown disks); of the points the
vehicle could reach before the obstacle's grown disk has left the corridor for
good (`arrival_test`, `_reachable`) the nearest counts as in the baseline, then the baseline's static finding, severity, danger and latch
(core/assessment.py `evaluate`) unchanged.
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple

import msgspec
import numpy as np
from msgspec import Meta

from common.config import ConfigError
from common.schemas import MAX_TILE_FRAMES, Obstacle, PerceivedObstacles, VehicleState
from common.vehicle import VehicleProfile
from common.world import StaticMap
from services.threat.core import ThreatCore, ThreatParams, TileSpec, kernels
from services.threat.core.assessment import Assessment, EmergencyLatch, Finding, evaluate, static_finding
from services.threat.predictive import motion
from services.threat.predictive.motion import MotionModel, Prediction, at_times, cv_prediction
from services.threat.predictive.tracker import NS, Track, TrackerParams, Tracks, finite, step


CV_HORIZONS_S = np.arange(1, 7) * kernels.PREDICTION_STEP_S  # use_model = false: the points constant velocity is
# interpolated between (exact: it is linear)


class ModelParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The `[model]` table (README.md, "Parameters")."""

    # The motion model (.npz); "": the shipped models/threat-motion.npz. Relative paths from the working directory.
    model_file: str = ""
    # false: constant velocity from the tracks (no model file read).
    use_model: bool = True
    # SDF frames per tile; frame k is k * frame_step_s after the tile's stamp.
    frames: Annotated[int, Meta(ge=1, le=MAX_TILE_FRAMES)] = 7
    frame_step_s: Annotated[float, Meta(gt=0.0, le=1.0)] = 0.25
    # A predicted disk grows by this many sigmas of its position error ...
    growth_sigmas: Annotated[float, Meta(ge=0.0, le=5.0)] = 2.0
    # ... at most this much [m].
    max_growth_m: Annotated[float, Meta(ge=0.0, le=5.0)] = 1.0
    # The corridor test's disks grow by this many sigmas (capped the same): 0 = the mean prediction.
    ebrake_sigmas: Annotated[float, Meta(ge=0.0, le=5.0)] = 0.0
    # A corridor point counts only if the vehicle could reach it before the obstacle's grown disk has left the
    # corridor for good (README.md, "Severity, danger and the e-brake"); false: every corridor point counts.
    arrival_test: bool = True
    # The tracker ([model.tracker]).
    tracker: TrackerParams = TrackerParams()


class PredictiveState(msgspec.Struct, frozen=True):
    latch: EmergencyLatch = EmergencyLatch()
    direction: int = 1  # last travel direction seen while moving
    tracks: Tracks = Tracks()


class Predicted(NamedTuple):
    """One obstacle's trajectory, relative to `base_ns`: the reckoning of the module docstring."""

    obstacle_id: str
    x: float  # position at base_ns
    y: float
    radius_m: float
    base_ns: int  # the time the displacements start from (a track's last update, else now)
    pred: Prediction


class PredictiveThreat:
    """The `predictive` implementation of core/model.py's ThreatModel."""

    name = "predictive"
    version = "1"

    def __init__(self, static: StaticMap, vehicle: VehicleProfile, spec: TileSpec, params: ThreatParams,
                 mp: ModelParams, motion_model: MotionModel | None) -> None:
        self.base = ThreatCore(static, vehicle, spec, params)  # the baseline's world, corridor and kernels
        self.vehicle, self.spec, self.params, self.mp = vehicle, spec, params, mp
        self.model_params = dict(params.model)
        self.motion = motion_model
        self.model_sha256 = motion_model.sha256 if motion_model is not None else ""
        self.frames = mp.frames
        self.frame_step_s = mp.frame_step_s if mp.frames > 1 else 0.0
        self.horizons_s = motion_model.horizons_s if motion_model is not None else CV_HORIZONS_S

    # -- the contract ------------------------------------------------------------------
    def initial_state(self) -> PredictiveState:
        return PredictiveState()

    def observe(self, mstate: PredictiveState, msg: PerceivedObstacles) -> PredictiveState:
        tracks = step(mstate.tracks, list(msg.obstacles), msg.header.stamp_ns, self.mp.tracker)
        return msgspec.structs.replace(mstate, tracks=tracks)

    def resume(self, mstate: PredictiveState, direction: int) -> PredictiveState:
        return msgspec.structs.replace(mstate, direction=direction)

    def assess(self, mstate: PredictiveState, state: VehicleState, obstacles: list[Obstacle],
               now_ns: int) -> tuple[Assessment, PredictiveState]:
        p = self.params
        direction = mstate.direction
        if abs(state.v) >= p.stationary_speed_mps:
            direction = 1 if state.v > 0 else -1
        corridor = self.base.corridor(state, direction)
        findings = self._dynamic_findings(corridor, state.v, self.reckon(mstate, obstacles, now_ns), now_ns)
        if p.static_threats:
            wall = static_finding(corridor, state.v, self.base.static)
            if wall is not None:
                findings.append(wall)
        result, latch = evaluate(findings, state.v, self.vehicle, p, mstate.latch, now_ns)
        return (msgspec.structs.replace(result, direction=direction),
                msgspec.structs.replace(mstate, latch=latch, direction=direction))

    def sdf(self, mstate: PredictiveState, state: VehicleState, obstacles: list[Obstacle], now_ns: int) -> np.ndarray:
        spec, static = self.spec, self.base.static
        predicted = self.reckon(mstate, obstacles, now_ns)
        out = np.empty((self.frames, spec.rows, spec.cols), dtype=np.float32)
        times = np.arange(self.frames) * self.mp.frame_step_s
        disks = self.disks_at(predicted, times, now_ns, self.mp.growth_sigmas)
        for k in range(self.frames):
            kernels.build_tile_into(self.base.static_cost, static.west_x, static.north_y, static.resolution_m,
                                    float(state.x), float(state.y), float(spec.resolution_m),
                                    float(spec.inflation_m), np.ascontiguousarray(disks[:, k, [0, 1, 4]]), out[k])
        return out

    # -- prediction --------------------------------------------------------------------
    def reckon(self, mstate: PredictiveState, obstacles: list[Obstacle], now_ns: int) -> list[Predicted]:
        """Every obstacle to be reckoned with at now_ns (the module docstring), perceived ones in their order,
        then the coasting tracks by id."""
        tr_params = self.mp.tracker
        tracks = mstate.tracks
        fresh = {tr.obstacle_id: tr for tr in tracks.tracks
                 if tr.stamp_ns == tracks.stamp_ns and tr.confirmed(tr_params)}
        out, used = [], set()
        for ob in obstacles:
            if not finite(ob):
                continue
            tr = fresh.get(ob.id)
            if tr is not None and tr.id not in used:
                used.add(tr.id)
                out.append(self._from_track(tr))
            else:
                pred = cv_prediction_of(ob, self.horizons_s, self._sigma_cv(ob))
                out.append(Predicted(ob.id, ob.x, ob.y, ob.radius_m, now_ns, pred))
        for tr in tracks.tracks:
            if tr.id in used or not tr.confirmed(tr_params) or tr.stamp_ns == tracks.stamp_ns:
                continue
            if tr.coasting_ok(now_ns, tr_params):
                out.append(self._from_track(tr))
        return out

    def _from_track(self, tr: Track) -> Predicted:
        if self.motion is not None:
            pred = self.motion.predict(tr)
        else:
            pred = cv_prediction(tr, self.horizons_s)
        return Predicted(tr.obstacle_id, tr.x.p, tr.y.p, tr.radius_m, tr.stamp_ns, pred)

    def _sigma_cv(self, ob: Obstacle) -> np.ndarray:
        """(H + 1,) constant velocity's error for an untracked obstacle at its perceived speed."""
        if self.motion is None:
            return np.zeros(len(self.horizons_s) + 1)
        return self.motion.sigma_cv(motion.kind_index(ob.kind), math.sqrt(ob.vx * ob.vx + ob.vy * ob.vy))

    def disks_at(self, predicted: list[Predicted], times_s: np.ndarray, now_ns: int, sigmas: float) -> np.ndarray:
        """(n, len(times), 5): x, y, vx, vy, grown radius of each obstacle at now + times."""
        out = np.empty((len(predicted), len(times_s), 5))
        for i, p in enumerate(predicted):
            tau = max(now_ns - p.base_ns, 0) * NS + np.asarray(times_s, dtype=np.float64)
            # sigma is the whole error of this prediction from this filter (the held-out tracks' error, the
            # filter's velocity error in it): no separate growth of the filter's variance on top.
            dx, dy, vx, vy, sigma = at_times(p.pred, self.horizons_s, tau)
            out[i, :, 0], out[i, :, 1] = p.x + dx, p.y + dy
            out[i, :, 2], out[i, :, 3] = vx, vy
            out[i, :, 4] = p.radius_m + np.minimum(sigmas * sigma, self.mp.max_growth_m)
        return out

    def _dynamic_findings(self, corridor, speed_mps: float, predicted: list[Predicted], now_ns: int) -> list[Finding]:
        """The baseline's corridor test (kernels.corridor_disks) at each predicted point; per obstacle the
        nearest (the earliest on a tie), as the kernel picks among its own constant-velocity points."""
        if not predicted:
            return []
        p = self.params
        n_t = int(math.ceil(p.prediction_s / kernels.PREDICTION_STEP_S - 1e-9)) if p.prediction_s > 0.0 else 0
        times = np.minimum(np.arange(n_t + 1) * kernels.PREDICTION_STEP_S, p.prediction_s)
        gaps, closing = self._in_corridor(corridor, speed_mps, self.disks_at(predicted, times, now_ns,
                                                                             self.mp.ebrake_sigmas))
        if self.mp.arrival_test:
            grown, _ = self._in_corridor(corridor, speed_mps, self.disks_at(
                predicted, times, now_ns, max(self.mp.growth_sigmas, self.mp.ebrake_sigmas)))
            gaps = np.where(self._reachable(gaps, grown, times, speed_mps, corridor.direction), gaps, np.nan)
        findings = []
        for i, ob in enumerate(predicted):
            hit = np.flatnonzero(~np.isnan(gaps[i]))
            if hit.size:
                j = int(hit[np.argmin(gaps[i, hit])])  # argmin: the first of equal gaps
                findings.append(Finding(ob.obstacle_id, float(gaps[i, j]), float(closing[i, j]), static=False))
        return findings


    @staticmethod
    def _in_corridor(corridor, speed_mps: float, disks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, times) gap (NaN: out of the corridor) and closing speed of each disk at each time."""
        rows = np.ascontiguousarray(disks.reshape(-1, 5))
        gaps, closing = np.empty(len(rows)), np.empty(len(rows))
        kernels.corridor_disks(rows, 0.0, abs(float(speed_mps)), *corridor.arc(), float(corridor.lead_m),
                               float(corridor.half_width_m), float(corridor.outer_extra_m), float(corridor.length_m),
                               gaps, closing)
        return gaps.reshape(disks.shape[:2]), closing.reshape(disks.shape[:2])

    def _reachable(self, gaps: np.ndarray, grown_gaps: np.ndarray, times: np.ndarray, speed_mps: float,
                   direction: int) -> np.ndarray:
        """Which corridor points can be met: the vehicle's front, from its speed at full acceleration up to its
        top speed, could reach the point's gap no later than `reaction_time_s` after the obstacle's grown disk
        has left the corridor for good (its first predicted time out after its last one in). An obstacle whose
        grown disk is still in the corridor at the last predicted time has not left: all its points count."""
        veh = self.vehicle
        top = veh.max_speed_mps if direction > 0 else veh.max_reverse_speed_mps
        arrival = earliest_arrival_s(np.nan_to_num(gaps, nan=0.0), abs(float(speed_mps)), veh.max_accel_mps2, top)
        inside = ~np.isnan(grown_gaps)
        clear_s = np.full(len(gaps), np.inf)
        for i in range(len(gaps)):
            hit = np.flatnonzero(inside[i])
            if hit.size and hit[-1] + 1 < len(times):
                clear_s[i] = times[hit[-1] + 1]
            elif not hit.size:
                clear_s[i] = times[0]
        return arrival <= clear_s[:, None] + self.params.reaction_time_s


def earliest_arrival_s(gap_m: np.ndarray, speed_mps: float, accel_mps2: float, top_mps: float) -> np.ndarray:
    """The least time to cover gap_m from speed_mps at accel_mps2 up to top_mps (a speed already above it held)."""
    top = max(top_mps, speed_mps, 1e-3)
    t_top = (top - speed_mps) / accel_mps2
    d_top = (speed_mps + top) / 2.0 * t_top
    accelerating = (np.sqrt(speed_mps * speed_mps + 2.0 * accel_mps2 * np.minimum(gap_m, d_top)) - speed_mps) / accel_mps2
    return np.where(gap_m <= d_top, accelerating, t_top + (gap_m - d_top) / top)


def cv_prediction_of(ob: Obstacle, horizons_s: np.ndarray, sigma_cv: np.ndarray) -> Prediction:
    """An untracked obstacle: constant velocity from its perceived velocity; sigma_cv (H + 1,) from 0."""
    h = np.concatenate([[0.0], horizons_s])
    return Prediction(ob.vx * h, ob.vy * h, sigma_cv, False)


def load_model(mp: ModelParams) -> MotionModel | None:
    """The model file `mp` names (None with use_model = false); ConfigError names model_file."""
    if not mp.use_model:
        return None
    path = mp.model_file or str(motion.SHIPPED)
    try:
        return MotionModel.load(path)
    except FileNotFoundError:
        raise ConfigError(f"[model] model_file = {path!r}: no such file (steerstack train threat writes one)") \
            from None
    except (ValueError, KeyError, OSError) as exc:
        raise ConfigError(f"[model] model_file = {path!r}: not a threat motion model ({exc})") from None
