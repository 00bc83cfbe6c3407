"""The contract of a threat implementation's pure core: what the threat shell, the evaluator and replay call.

An implementation (`baseline`: services/threat/baseline.py; `predictive`:
services/threat/predictive/) is found by name through the `steerstack.threats`
entry-point group (services/threat/registry.py) and built once per vehicle.
The shell (node.py) is generic over it and owns what every implementation
must do the same way (docs/threat-models.md): staleness (a state older than
`params.max_state_age_s` is never assessed, so a set e-brake is never
released on stale state), the e-brake heartbeat while set, the order flags go
out in, the message stamps.

Determinism: every method is a pure function of its arguments (and of what
was fixed at build: world, vehicle, parameters, model file), so replay gives
the same tiles and assessments bit for bit. The evolving state (`mstate`:
latch, tracks, ...) is passed in and returned, never kept on the side.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from common.schemas import Obstacle, PerceivedObstacles, VehicleState
from common.vehicle import VehicleProfile
from services.threat.core.assessment import Assessment
from services.threat.core.params import ThreatParams, TileSpec


class ThreatModel(Protocol):
    name: str  # the entry-point name it was built under
    version: str
    vehicle: VehicleProfile
    spec: TileSpec  # the tile's geometry (rows, cols, resolution, inflation)
    params: ThreatParams  # the shell's and the corridor assessment's parameters
    model_params: dict[str, Any]  # the implementation's own [model] table, as given (ThreatConfig)
    model_sha256: str  # of the model file it loaded ("" when none)
    frames: int  # SDF frames per tile (1: the present only)
    frame_step_s: float  # s between frames (0.0 with one frame)

    def initial_state(self) -> Any:
        """The state before any input (no latch, no tracks)."""

    def observe(self, mstate: Any, msg: PerceivedObstacles) -> Any:
        """A perception message arrived (tracking updates here; a stateless model returns mstate). Time is the
        message's own `header.stamp_ns`, never the receipt time: replay folds the recorded messages through
        `observe` in order and gets the same state."""

    def resume(self, mstate: Any, direction: int) -> Any:
        """`mstate` with the travel direction a recorded assessment names: where replay starts one assessment
        from (the latch moves on assessments that publish nothing, so it is not recoverable)."""

    def assess(self, mstate: Any, state: VehicleState, obstacles: list[Obstacle],
               now_ns: int) -> tuple[Assessment, Any]:
        """Severity, danger, the travel direction and the latched e-brake decision for a fresh state, given the
        latest perceived obstacles (a tracker may use its tracks instead); the new mstate."""

    def sdf(self, mstate: Any, state: VehicleState, obstacles: list[Obstacle], now_ns: int) -> np.ndarray:
        """The float32 cost tile(s) centred on the state: shape (frames, rows, cols), C order (tile.py has the
        conventions). Reads mstate, never changes it (the shell builds it outside its lock)."""
