"""The threat node: state and perception in; SDF tile, assessment and e-brake flag out, written once.

The Zenoh shell (service.py) schedules it on its 10 Hz loop and on every
perception message; the closed-loop evaluator schedules it in lockstep; replay
rebuilds tiles and assessments with the same message builders
(docs/design.md, "One node per service").

Per cycle: a state older than the core's `max_state_age_s` gives no tile and no
assessment (the planner then sees the SDF go stale and stops: stale safety
input is never free space), only the e-brake heartbeat. A new perception
message is assessed at once as well, so a rising emergency goes out without
waiting for the loop. The e-brake flag is sent the moment the latched flag
changes and on every cycle while it is set, through `send_ebrake`, called
under the node's lock so flags go out in the order they were decided.
"""

from __future__ import annotations

import threading
from typing import Callable, NamedTuple

import numpy as np

from common.clock import Stamper, now_ns
from common.schemas import (
    EmergencyBrake,
    Header,
    Obstacle,
    PerceivedObstacles,
    SdfTile,
    ThreatAssessment,
    ThreatConfig,
    VehicleState,
)
from services.threat.core import Assessment
from services.threat.core.model import ThreatModel
from services.threat.registry import config_msg as registry_config


def sdf_tile_msg(header: Header, model: ThreatModel, mstate, state: VehicleState, obstacles: list[Obstacle],
                 obstacles_seq: int) -> SdfTile:
    spec = model.spec
    frames = model.sdf(mstate, state, obstacles, header.stamp_ns)
    if frames.shape != (model.frames, spec.rows, spec.cols) or frames.dtype != np.float32:
        raise ValueError(f"threat {model.name!r}: sdf() gave {frames.dtype} {frames.shape}, the contract is "
                         f"float32 {(model.frames, spec.rows, spec.cols)}")
    return SdfTile(header=header, center_x=state.x, center_y=state.y, resolution_m=spec.resolution_m,
                   rows=spec.rows, cols=spec.cols, data=np.ascontiguousarray(frames).tobytes(),
                   state_seq=state.header.seq, obstacles_seq=obstacles_seq, frames=model.frames,
                   frame_step_s=model.frame_step_s)


def assessment_msg(header: Header, result: Assessment, state: VehicleState, obstacles_seq: int) -> ThreatAssessment:
    return ThreatAssessment(header=header, severity=result.severity, danger=result.danger,
                            forward_distance_m=result.forward_distance_m, emergency=result.emergency,
                            obstacle_id=result.obstacle_id, state_seq=state.header.seq,
                            obstacles_seq=obstacles_seq, direction=result.direction)


class ThreatCycle(NamedTuple):
    sdf: SdfTile | None  # None: no state yet, or too old
    assessment: ThreatAssessment | None
    fresh: bool  # the state was young enough to assess


class ThreatNode:
    """One vehicle's threat logic (see the module docstring)."""

    def __init__(self, vehicle: str, model: ThreatModel, send_ebrake: Callable[[EmergencyBrake], None],
                 clock: Callable[[], int] = now_ns) -> None:
        self.vehicle = vehicle
        self.model = model
        self.send_ebrake = send_ebrake
        self.clock = clock
        self.mstate = model.initial_state()
        self.flag = False  # the latched e-brake flag last decided (and sent)
        self.obstacles: list[Obstacle] = []
        self.obstacles_seq = -1  # header.seq of the PerceivedObstacles held (replay names it)
        self.last: Assessment | None = None  # the latest assessment (the heartbeat's text)
        self._lock = threading.Lock()  # the shell calls from the loop and from the perception callback
        self.stamp_sdf = Stamper(vehicle, clock)
        self.stamp_threat = Stamper(vehicle, clock)
        self.stamp_ebrake = Stamper(vehicle, clock)
        self.stamp_config = Stamper(vehicle, clock)

    def fresh(self, state_age_s: float) -> bool:
        return state_age_s <= self.model.params.max_state_age_s

    def on_obstacles(self, msg: PerceivedObstacles, state: VehicleState | None, state_age_s: float) -> None:
        """Hold the new obstacles and assess them at once (an emergency does not wait for the loop)."""
        with self._lock:
            stamp = self.clock()
            self.obstacles, self.obstacles_seq = list(msg.obstacles), msg.header.seq
            self.mstate = self.model.observe(self.mstate, msg)
            if state is not None and self.fresh(state_age_s):
                self._assess(state, self.obstacles, stamp)

    def config_msg(self) -> ThreatConfig:
        """What this node runs (published at start and 1 Hz; replay rebuilds the model from it)."""
        return registry_config(self.model, self.stamp_config.header())

    def cycle(self, state: VehicleState | None, state_age_s: float) -> ThreatCycle:
        stamp = self.clock()
        if state is None:
            return ThreatCycle(None, None, False)
        if not self.fresh(state_age_s):
            with self._lock:
                self._heartbeat(stamp)
            return ThreatCycle(None, None, False)
        with self._lock:
            obstacles, obstacles_seq, mstate = self.obstacles, self.obstacles_seq, self.mstate
        # The tile is the expensive part: built outside the lock, so a perception callback is never held up.
        sdf = sdf_tile_msg(self.stamp_sdf.header(stamp), self.model, mstate, state, obstacles, obstacles_seq)
        with self._lock:
            # The perception held now, with the model state it was observed into: one may have arrived while
            # the tile was built, and an assessment of the old obstacles from the newer tracks would name inputs
            # that never went together (replay folds the recorded perception up to the seq it names).
            obstacles, obstacles_seq = self.obstacles, self.obstacles_seq
            result, sent = self._assess(state, obstacles, stamp)
            if not sent:
                self._heartbeat(stamp)
        return ThreatCycle(sdf, assessment_msg(self.stamp_threat.header(stamp), result, state, obstacles_seq), True)

    # -- helpers (caller holds the lock) ------------------------------------------
    def _assess(self, state: VehicleState, obstacles: list[Obstacle], stamp: int) -> tuple[Assessment, bool]:
        """Run the core; on a flag change send the e-brake at once. Returns (result, sent)."""
        result, self.mstate = self.model.assess(self.mstate, state, obstacles, stamp)
        changed = result.emergency != self.flag
        if changed:
            self.flag = result.emergency
            self._send(stamp, result.reason, result.forward_distance_m)
        self.last = result
        return result, changed

    def _heartbeat(self, stamp: int) -> None:
        if self.flag and self.last is not None:
            self._send(stamp, self.last.reason, self.last.forward_distance_m)

    def _send(self, stamp: int, reason: str, forward_distance_m: float | None) -> None:
        self.send_ebrake(EmergencyBrake(header=self.stamp_ebrake.header(stamp), active=self.flag,
                                        reason=reason, forward_distance_m=forward_distance_m))
