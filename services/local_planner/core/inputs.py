"""The core's plain inputs (no wire types): what one planning cycle sees.

The service converts wire messages into these; the evaluator and replay
build them directly. Arrays are float64 (int64 for labels), contiguous.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class VehicleStateIn:
    x: float  # rear axle, ENU [m]
    y: float
    psi: float  # body heading [rad]
    v: float  # signed speed [m/s]
    delta: float  # steering angle [rad]


@dataclass(frozen=True)
class PathIn:
    """Dense global path; `psi` is the body heading (reversed on reverse segments)."""

    route_id: str
    revision: int
    x: np.ndarray
    y: np.ndarray
    psi: np.ndarray
    v_max: np.ndarray  # speed limit magnitude [m/s]
    kappa: np.ndarray  # signed curvature [1/m]
    direction: np.ndarray  # +1 forward, -1 reverse
    segment_id: np.ndarray


@dataclass(frozen=True)
class TileIn:
    """Vehicle-centred cost tile, row 0 north (paper VI-A), possibly time-indexed (docs/wire-rules.md,
    "Time-indexed tiles"): frame k is the cost predicted k * frame_step_s after the tile's stamp, which is
    age_s before the cycle; a rollout point t s into the cycle reads the frame of t + age_s (core/frames.py)."""

    data: np.ndarray  # (rows, cols) float32, 0 free .. 1 obstacle: frame 0, the cost at the tile's stamp
    center_x: float
    center_y: float
    resolution_m: float
    frames: np.ndarray | None = None  # (frames, rows, cols) float32 with frames[0] == data; None: one frame
    frame_step_s: float = 0.0  # s between frames (> 0 with frames)
    age_s: float = 0.0  # cycle time - the tile's stamp [s], from recorded stamps only (>= 0)

    @property
    def n_frames(self) -> int:
        return 1 if self.frames is None else int(self.frames.shape[0])


@dataclass(frozen=True)
class ThreatIn:
    severity: float = 0.0  # s in [0, 1]
    danger: bool = False
    forward_distance_m: float | None = None


@dataclass(frozen=True)
class PlannerInputs:
    state: VehicleStateIn | None
    path: PathIn | None
    tile: TileIn | None
    threat: ThreatIn = field(default_factory=ThreatIn)
    active: bool = True  # mission manager start/stop
    emergency: bool = False  # the emergency flag (threat service)
    # Set by the shell when an input is stale ("stale_state", "stale_sdf", ...):
    # stale safety inputs are treated like an emergency, never like free space.
    unavailable: str = ""


def path_from_lists(route_id: str, revision: int, x, y, psi, v_max, kappa, direction, segment_id) -> PathIn:
    f = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731
    i = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
    return PathIn(route_id, revision, f(x), f(y), f(psi), f(v_max), f(kappa), i(direction), i(segment_id))
