"""Wire messages <-> the planner core's inputs and outputs (no Zenoh, no decisions).

The node (node.py) converts with these and nothing else, so every scheduler of
the node (shell, replay, evaluator) hands the core the same arrays.
"""

from __future__ import annotations

import numpy as np

from common.clock import Stamper
from common.schemas import (
    Blockage,
    CandidateCosts,
    Completion,
    GlobalPath,
    InputRefs,
    PlannerStatus,
    SdfTile,
    ThreatAssessment,
    Trajectory,
    VehicleState,
)
from services.local_planner.core import (
    ThreatIn,
    TileIn,
    VehicleStateIn,
    path_from_lists,
)
from services.local_planner.core.frames import tile_age_s
from services.local_planner.core.planner import PlanOutput, TrajectoryOut


def state_in(m: VehicleState) -> VehicleStateIn:
    return VehicleStateIn(m.x, m.y, m.psi, m.v, m.delta)


def tile_in(m: SdfTile) -> TileIn:
    """One frame, for a consumer that cannot read frames (the evaluator's baseline planners): a time-indexed
    tile's cell-wise maximum, every predicted position at every time (docs/wire-rules.md: safe, and stricter)."""
    data = _cells(m)
    return TileIn(data[0] if m.frames == 1 else data.max(axis=0), m.center_x, m.center_y, m.resolution_m)


def tile_frames_in(m: SdfTile, cycle_ns: int) -> TileIn:
    """The tile as the planner core reads it at the cycle `cycle_ns`: every frame (each rollout step reads its
    own, core/frames.py) and its age from the two recorded stamps, so replay reads the same frames. One frame
    is the tile exactly as `tile_in` gives it."""
    data = _cells(m)
    return TileIn(data[0], m.center_x, m.center_y, m.resolution_m, frames=data if m.frames > 1 else None,
                  frame_step_s=m.frame_step_s, age_s=tile_age_s(cycle_ns, m.header.stamp_ns))


def _cells(m: SdfTile) -> np.ndarray:
    # frames * rows * cols * 4 == len(data) is a wire invariant (SdfTile.__post_init__, docs/wire-rules.md).
    return np.frombuffer(m.data, dtype=np.float32).reshape(m.frames, m.rows, m.cols)


def path_in(m: GlobalPath):
    return path_from_lists(m.route_id, m.revision, m.x, m.y, m.psi, m.v_max, m.kappa, m.direction, m.segment_id)


def threat_in(m: ThreatAssessment) -> ThreatIn:
    return ThreatIn(m.severity, m.danger, m.forward_distance_m)


def trajectory_msg(stamper: Stamper, traj: TrajectoryOut, cycle_ns: int, refs: InputRefs,
                   origin: str = "cycle") -> Trajectory:
    return Trajectory(
        header=stamper.header(), cycle_time_ns=cycle_ns, x=traj.x.tolist(), y=traj.y.tolist(),
        psi=traj.psi.tolist(), v=traj.v.tolist(), delta=traj.delta.tolist(), t=traj.t.tolist(),
        source=traj.source, reason=traj.reason, inputs=refs, origin=origin,
    )


def status_msg(stamper: Stamper, out: PlanOutput, cycle_ns: int, active: bool, refs: InputRefs,
               route_id: str = "") -> PlannerStatus:
    d = out.diagnostics
    cands = None
    if d.candidates is not None:
        c = d.candidates.costs
        cands = CandidateCosts(
            goal=c.goal.tolist(), heading=c.heading.tolist(), path=c.path.tolist(), obs=c.obs.tolist(),
            total=np.where(np.isfinite(c.total), c.total, -1.0).tolist(), feasible=c.feasible.tolist(),
            steer_rate=d.candidates.rates.tolist(),
        )
    comp = None
    if d.completion is not None:
        r = d.completion
        comp = Completion(*(float(a) for a in (r.score, r.rule_stopped_near, r.rule_passed_goal, r.rule_very_near,
                                               r.near_goal, r.very_near_goal, r.stopped, r.high_progress)),
                          bool(r.passed_goal), bool(r.completed))
    b = d.blockage
    blockage = Blockage(distance_m=b.distance_m, x=b.x, y=b.y, radius_m=b.radius_m) if b is not None else None
    return PlannerStatus(
        header=stamper.header(), cycle_time_ns=cycle_ns, active=active, reason=out.trajectory.reason,
        source=out.trajectory.source, stage_ns=list(d.stage_ns), chosen=d.chosen, n_feasible=d.n_feasible,
        candidates=cands, completion=comp, progress=float(d.progress), pointer=int(d.pointer),
        lateral_deviation_m=float(d.lateral_deviation_m), lookahead_m=float(d.lookahead_m), d_eff_m=float(d.d_eff_m),
        zone=d.zone, v_target_mps=float(d.v_target_mps), direction=int(d.direction),
        sigma=float(d.candidates.costs.sigma) if d.candidates is not None else 0.0, inputs=refs, route_id=route_id,
        blockage=blockage,
    )
