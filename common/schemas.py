"""Every wire message of steerstack, as frozen msgspec Structs.

One source of truth for the wire (docs/style.md, 4; docs/wire-rules.md). Each message carries a
`Header`: vehicle id, a per-publisher sequence number, the source stamp in ns
(the stamp is set where the data is produced, never on arrival) and the schema
version. Evolve the msgspec way: append fields with defaults, never change a
type; readers ignore unknown fields (msgspec's default).

Units are SI and in the field names where they are not obvious; angles are
radians, ENU frame, heading `psi` counter-clockwise from +x (east).

Encoding: msgspec JSON (`encode` / `decode` below). Large arrays (the SDF
tile) travel as a raw `bytes` field with shape and dtype beside it.

Cross-field invariants (parallel arrays of one length, finite physical
numbers, a tile's byte count) are each message's `__post_init__`: they hold
for every message built here and every one decoded, since msgspec turns the
ValueError into a ValidationError while decoding. The header-vs-key check
needs the key and lives in `common/wire.py`. The rules: docs/wire-rules.md.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta

SCHEMA_VERSION = 1

NonNeg = Annotated[float, Meta(ge=0.0)]
Unit = Annotated[float, Meta(ge=0.0, le=1.0)]


class Header(msgspec.Struct, frozen=True, forbid_unknown_fields=False):
    vehicle: str
    seq: Annotated[int, Meta(ge=0)]
    stamp_ns: Annotated[int, Meta(ge=0)]
    schema_version: int = SCHEMA_VERSION


# --- invariant checks (used by the __post_init__ hooks below) ----------------
# A ValueError raised while decoding reaches the caller as a ValidationError
# whose text is ours alone at the root (nested ones get " - at `$.field`"), so
# every message starts with the type's name.


def _finite(msg: msgspec.Struct, *names: str) -> None:
    """Each named scalar is finite (None passes: an optional field left empty)."""
    for name in names:
        value = getattr(msg, name)
        if value is not None and not math.isfinite(value):
            raise ValueError(f"{type(msg).__name__}.{name} = {value!r} is not finite")


def _finite_arrays(msg: msgspec.Struct, *names: str) -> None:
    for name in names:
        values = getattr(msg, name)
        # The sum is finite when every value is (NaN and inf carry through it); only a sum that is not, or that
        # overflowed, needs the value-by-value test (three times as slow: 6.5 against 2.1 us for 600 values).
        if not math.isfinite(sum(values)) and not all(map(math.isfinite, values)):
            i = next(i for i, v in enumerate(values) if not math.isfinite(v))
            raise ValueError(f"{type(msg).__name__}.{name}[{i}] = {values[i]!r} is not finite")


def _same_length(msg: msgspec.Struct, *names: str) -> None:
    """Parallel arrays: one entry per point in each."""
    lengths = [len(getattr(msg, name)) for name in names]
    if len(set(lengths)) > 1:
        listed = ", ".join(f"{name} {n}" for name, n in zip(names, lengths))
        raise ValueError(f"{type(msg).__name__}: arrays of one entry per point differ in length: {listed}")


def _each_in(msg: msgspec.Struct, name: str, allowed: tuple[int, ...]) -> None:
    values = getattr(msg, name)
    bad = next((i for i, v in enumerate(values) if v not in allowed), None)
    if bad is not None:
        raise ValueError(f"{type(msg).__name__}.{name}[{bad}] = {values[bad]!r} must be one of {list(allowed)}")


def _one_of(msg: msgspec.Struct, name: str, allowed: tuple[int, ...]) -> None:
    value = getattr(msg, name)
    if value not in allowed:
        raise ValueError(f"{type(msg).__name__}.{name} = {value!r} must be one of {list(allowed)}")


# --- vehicle (localization, perception, ground truth) -----------------------


class VehicleState(msgspec.Struct, frozen=True):
    """Localization output: rear-axle pose, signed speed, steering angle."""

    header: Header
    x: float
    y: float
    psi: float
    v: float  # m/s, negative when reversing
    delta: float  # rad, front-wheel steering angle

    def __post_init__(self) -> None:
        _finite(self, "x", "y", "psi", "v", "delta")


class Obstacle(msgspec.Struct, frozen=True):
    """A perceived obstacle as a disk (pedestrians, vehicles, poles)."""

    id: str
    kind: str  # "pedestrian" | "vehicle" | "static" | ...
    x: float
    y: float
    radius_m: NonNeg
    vx: float = 0.0
    vy: float = 0.0

    def __post_init__(self) -> None:
        _finite(self, "x", "y", "radius_m", "vx", "vy")


class PerceivedObstacles(msgspec.Struct, frozen=True):
    header: Header
    obstacles: list[Obstacle] = []
    sensor_range_m: NonNeg = 0.0

    def __post_init__(self) -> None:
        _finite(self, "sensor_range_m")


class GroundTruth(msgspec.Struct, frozen=True):
    """The simulator's true state, for evaluation only (never a planner input)."""

    header: Header
    x: float
    y: float
    psi: float
    v: float
    delta: float
    collision: bool
    min_clearance_m: float  # true footprint to nearest true obstacle
    distance_travelled_m: NonNeg = 0.0
    sim_time_s: NonNeg = 0.0

    def __post_init__(self) -> None:
        _finite(self, "x", "y", "psi", "v", "delta", "min_clearance_m", "distance_travelled_m", "sim_time_s")


# --- global planner ---------------------------------------------------------


class GlobalPath(msgspec.Struct, frozen=True):
    """Dense global path, one entry per waypoint (<= 0.25 m spacing).

    `psi` is the vehicle's body heading at the waypoint: on a reverse segment
    (direction -1) it points opposite to the direction of travel. The seven
    arrays have one entry per waypoint each; the numbers are finite.
    """

    header: Header
    route_id: str
    revision: int
    x: list[float]
    y: list[float]
    psi: list[float]
    v_max: list[float]  # m/s, speed limit magnitude at each waypoint
    kappa: list[float]  # 1/m, signed curvature
    direction: list[int]  # +1 forward, -1 reverse
    segment_id: list[int]
    strategy: str = "waypoints"

    def __post_init__(self) -> None:
        _same_length(self, "x", "y", "psi", "v_max", "kappa", "direction", "segment_id")
        _finite_arrays(self, "x", "y", "psi", "v_max", "kappa")
        _each_in(self, "direction", (1, -1))


class Pose2D(msgspec.Struct, frozen=True):
    x: float
    y: float
    psi: float | None = None  # None: heading follows the route


class Region(msgspec.Struct, frozen=True):
    """A disk the route must keep the rear axle out of (a blockage seen by the local planner)."""

    x: float
    y: float
    radius_m: float


class PlanRequest(msgspec.Struct, frozen=True):
    """Body of the global planner's `plan` query.

    Only its types are checked on decode: the planner answers a request it
    cannot plan (non-finite pose, directions not one per waypoint, ...) with
    `PlanReply(ok=False, reason=...)` naming the problem.
    """

    vehicle: str
    route_id: str
    start: Pose2D
    waypoints: list[Pose2D]
    strategy: str = "waypoints"
    # Optional per-waypoint direction (+1/-1) of the leg that ends there.
    directions: list[int] = []
    v_max_mps: float | None = None
    avoid: list[Region] = []  # a replan's regions to keep out of; a strategy that cannot must refuse
    # Coverage tasks (strategy `coverage`): the waypoints are the field's closed boundary ring.
    implement_width_m: float | None = None  # swath width of one row
    headland_m: float | None = None  # width of the turning strip inside the boundary


class PlanReply(msgspec.Struct, frozen=True):
    ok: bool
    reason: str = ""
    path: GlobalPath | None = None
    # Diagnostics of the plan (also on a refusal): planning_time_ms, expanded_nodes, path_length_m, ...
    stats: dict[str, float] = {}


# --- threat assessment ------------------------------------------------------


TILE_ITEMSIZE = {"float32": 4}  # bytes per cell of each SdfTile.dtype


MAX_TILE_FRAMES = 32


class SdfTile(msgspec.Struct, frozen=True):
    """Vehicle-centred cost tile: 0.0 free .. 1.0 obstacle (paper VI-A).

    Row 0 is the northern edge (pixel y grows southwards, as in VI-A).
    `data` is row-major `dtype`: `frames` frames of `rows * cols` cells each,
    exactly `frames * rows * cols * itemsize` bytes. Frame 0 is the world at
    the tile's stamp; frame k (a predictive threat service) is the predicted
    cost `k * frame_step_s` later (docs/wire-rules.md, "Time-indexed tiles"):
    a planner reads frame min(round(t / frame_step_s), frames - 1) for a pose
    t seconds into its rollout, and one frame is the tile as it always was.
    Cell values are not checked (the planner treats a NaN cell as an obstacle).
    """

    header: Header
    center_x: float  # ENU position the tile is centred on
    center_y: float
    resolution_m: Annotated[float, Meta(gt=0.0)]
    rows: Annotated[int, Meta(ge=1)]
    cols: Annotated[int, Meta(ge=1)]
    data: bytes
    dtype: Literal["float32"] = "float32"
    state_seq: int = -1  # the VehicleState it was centred on
    obstacles_seq: int = -1  # the PerceivedObstacles stamped into it (-1: none received yet)
    frames: Annotated[int, Meta(ge=1, le=MAX_TILE_FRAMES)] = 1
    frame_step_s: float = 0.0  # s between frames (> 0 when frames > 1)

    def __post_init__(self) -> None:
        _finite(self, "center_x", "center_y", "resolution_m", "frame_step_s")
        if self.resolution_m <= 0.0:
            raise ValueError(f"SdfTile.resolution_m = {self.resolution_m!r} must be > 0")
        if self.rows < 1 or self.cols < 1:
            raise ValueError(f"SdfTile.rows, cols = {self.rows}, {self.cols} must both be >= 1")
        if not 1 <= self.frames <= MAX_TILE_FRAMES:
            raise ValueError(f"SdfTile.frames = {self.frames} must be in [1, {MAX_TILE_FRAMES}]")
        if self.frames > 1 and not self.frame_step_s > 0.0:
            raise ValueError(f"SdfTile.frame_step_s = {self.frame_step_s!r} must be > 0 with {self.frames} frames")
        expected = self.frames * self.rows * self.cols * TILE_ITEMSIZE[self.dtype]
        if len(self.data) != expected:
            raise ValueError(
                f"SdfTile.data has {len(self.data)} bytes, frames * rows * cols * itemsize = "
                f"{self.frames} * {self.rows} * {self.cols} * {TILE_ITEMSIZE[self.dtype]} = {expected}"
            )


class ThreatAssessment(msgspec.Struct, frozen=True):
    header: Header
    severity: Unit  # s in [0, 1] (paper V-D)
    danger: bool  # a danger-level obstacle caps d_eff (paper V-B)
    forward_distance_m: float | None = None  # to the nearest corridor obstacle
    emergency: bool = False
    obstacle_id: str = ""
    state_seq: int = -1
    obstacles_seq: int = -1  # the PerceivedObstacles assessed (-1: none received yet)
    direction: int = 0  # travel direction the corridor was laid in (+1/-1; 0: not recorded)

    def __post_init__(self) -> None:
        _finite(self, "severity", "forward_distance_m")
        _one_of(self, "direction", (1, -1, 0))


class EmergencyBrake(msgspec.Struct, frozen=True):
    """The emergency flag on its own key: on change, and as a heartbeat while set."""

    header: Header
    active: bool
    reason: str = ""
    forward_distance_m: float | None = None

    def __post_init__(self) -> None:
        _finite(self, "forward_distance_m")


# --- mission manager --------------------------------------------------------


class PlannerCommand(msgspec.Struct, frozen=True):
    """The mission manager's order to the local planner (latest wins)."""

    header: Header
    active: bool
    context: str = "open_area_following"
    route_id: str = ""
    mission_id: str = ""


TASK_KINDS = ("goto", "route", "cover", "park", "wait")
# What a task that names no strategy / context gets (context None: the mission request's `context`).
TASK_DEFAULTS: dict[str, tuple[str, str | None]] = {
    "goto": ("auto", "precision_arrival"),
    "route": ("waypoints", None),
    "cover": ("coverage", None),
    "park": ("hybrid_astar", "reverse_docking"),
    "wait": ("", None),
}


class MissionTask(msgspec.Struct, frozen=True):
    """One task of a mission (docs/wire-rules.md, "Missions and tasks").

    `waypoints`: the goal pose (goto, park: one, park with a heading), the
    route (route), the field's boundary ring (cover), none (wait).
    `strategy` / `context` "": the kind's default (TASK_DEFAULTS).
    """

    kind: Literal["goto", "route", "cover", "park", "wait"]
    waypoints: list[Pose2D] = []
    directions: list[int] = []  # per waypoint (+1/-1): the direction of the leg ending there
    context: str = ""
    strategy: str = ""
    implement_width_m: float | None = None  # cover
    headland_m: float | None = None  # cover
    duration_s: float = 0.0  # wait: how long the vehicle stands
    name: str = ""


class MissionRequest(msgspec.Struct, frozen=True):
    """Body of the mission manager's `command` query (the mission manager
    answers a start it cannot take with `ok=False` and the reason).

    A mission is `tasks`, in order; a request with `waypoints` and no tasks is
    one `route` task (`waypoints`, `directions`, `strategy`). `context` is the
    context of every task that names none.
    """

    action: Literal["load", "start", "pause", "resume", "abort", "status"]  # start without waypoints: the loaded one
    mission_id: str = ""
    waypoints: list[Pose2D] = []
    directions: list[int] = []
    context: str = "open_area_following"
    strategy: str = "waypoints"
    tasks: list[MissionTask] = []


class MissionReply(msgspec.Struct, frozen=True):
    ok: bool
    state: str
    reason: str = ""


class MissionState(msgspec.Struct, frozen=True):
    """The mission manager's state (services/mission_manager/README.md, "Transitions")."""

    header: Header
    state: str  # top level: IDLE, ACTIVE, PAUSED, EMERGENCY_STOP, COMPLETED, FAILED
    substate: str = ""  # inside ACTIVE: PLANNING, EXECUTING/FORWARD, EXECUTING/REVERSING, EXECUTING/STANDING, RECOVERING
    mission_id: str = ""
    reason: str = ""  # the cause of the last transition, or the planner's hold
    progress: Unit = 0.0
    task_index: int = -1  # the task in progress (-1: none)
    task_count: int = 0
    task_kind: str = ""
    transition: str = ""  # the name of the last transition (its row in the table)
    hold: str = ""  # the planner's reason for holding the vehicle ("" while it optimizes)

    def __post_init__(self) -> None:
        _finite(self, "progress")


# --- local planner ----------------------------------------------------------


class InputRefs(msgspec.Struct, frozen=True):
    """Sequence numbers of the inputs one trajectory was computed from (-1: none),
    and the two shell decisions no input message carries (replay needs them)."""

    state_seq: int = -1
    path_seq: int = -1
    sdf_seq: int = -1
    threat_seq: int = -1
    command_seq: int = -1
    ebrake_seq: int = -1
    unavailable: str = ""  # the staleness decision given to the core: "", "stale_state", "stale_sdf", "stale_command"
    emergency: bool = False  # the emergency flag given to the core (e-brake key or assessment, even a stale one)


class Trajectory(msgspec.Struct, frozen=True):
    """Time-indexed trajectory (paper I). Point 0 is one step ahead: the
    controller's immediate command; t is relative to `cycle_time_ns`. The six
    arrays have one entry per point each; the numbers are finite."""

    header: Header
    cycle_time_ns: int
    x: list[float]
    y: list[float]
    psi: list[float]
    v: list[float]
    delta: list[float]
    t: list[float]
    source: Literal["optimizer", "stop", "ebrake"]
    reason: str = ""
    inputs: InputRefs = InputRefs()
    # "cycle": a planning cycle; "ebrake": published by the e-brake callback on a rising edge
    # (core.emergency_trajectory of the latest state, outside the cycle; the planner state is untouched);
    # "cycle_ebrake": a planning cycle whose trajectory was replaced, at publication, by the e-brake
    # trajectory of its state because a rising edge arrived while it planned (`inputs` are the cycle's,
    # with `ebrake_seq` the newest e-brake message seen when it was published).
    origin: Literal["cycle", "ebrake", "cycle_ebrake"] = "cycle"

    def __post_init__(self) -> None:
        _same_length(self, "x", "y", "psi", "v", "delta", "t")
        _finite_arrays(self, "x", "y", "psi", "v", "delta", "t")


class CandidateCosts(msgspec.Struct, frozen=True):
    """One entry per candidate in each array; `total` is -1.0 for an infeasible one."""

    goal: list[float]
    heading: list[float]
    path: list[float]
    obs: list[float]
    total: list[float]
    feasible: list[bool]
    steer_rate: list[float]

    def __post_init__(self) -> None:
        _same_length(self, "goal", "heading", "path", "obs", "total", "feasible", "steer_rate")
        _finite_arrays(self, "goal", "heading", "path", "obs", "total", "steer_rate")


class Completion(msgspec.Struct, frozen=True):
    score: float
    rule_stopped_near: float
    rule_passed_goal: float
    rule_very_near: float
    near_goal: float
    very_near_goal: float
    stopped: float
    high_progress: float
    passed_goal: bool
    completed: bool

    def __post_init__(self) -> None:
        _finite(self, "score", "rule_stopped_near", "rule_passed_goal", "rule_very_near", "near_goal",
                "very_near_goal", "stopped", "high_progress")


class Blockage(msgspec.Struct, frozen=True):
    """Where the route ahead is blocked: no lateral offset within the corridor is free there."""

    distance_m: float  # along the route, from the vehicle
    x: float  # the blocked route point
    y: float
    radius_m: float  # the region a replan should keep the vehicle's rear axle out of

    def __post_init__(self) -> None:
        _finite(self, "distance_m", "x", "y", "radius_m")


class PlannerStatus(msgspec.Struct, frozen=True):
    header: Header
    cycle_time_ns: int
    active: bool
    reason: str
    source: str
    stage_ns: list[int]  # wall time per stage 1..7 (diagnostic, not replayed)
    chosen: int
    n_feasible: int
    candidates: CandidateCosts | None = None
    completion: Completion | None = None
    progress: float = 0.0
    pointer: int = 0
    lateral_deviation_m: float = 0.0
    lookahead_m: float = 0.0
    d_eff_m: float = 0.0
    zone: str = ""
    v_target_mps: float = 0.0
    direction: int = 1
    sigma: float = 0.0
    inputs: InputRefs = InputRefs()
    route_id: str = ""  # the route the planner state belongs to
    blockage: Blockage | None = None  # the route ahead is blocked there (reason "blocked" once at rest)

    def __post_init__(self) -> None:
        _finite(self, "progress", "lateral_deviation_m", "lookahead_m", "d_eff_m", "v_target_mps", "sigma")


class PlannerConfig(msgspec.Struct, frozen=True):
    """The local planner's configuration, at start and at 1 Hz (late joiners): with it a
    recording alone is enough to rebuild the planner (`steerstack replay`)."""

    header: Header
    vehicle_profile: dict[str, float | int | str]  # common.vehicle.VehicleProfile fields, as in its TOML
    default_context: str  # the mission context until a PlannerCommand names one
    optimizer_overrides: dict[str, float | int] = {}  # e.g. {"n_candidates": 64} (--candidates)
    rate_hz: float = 10.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0.0):
            raise ValueError(f"PlannerConfig.rate_hz = {self.rate_hz!r} must be a finite rate > 0")


class ThreatConfig(msgspec.Struct, frozen=True):
    """The threat service's configuration, at start and at 1 Hz (late joiners), like PlannerConfig:
    with it a recording alone rebuilds the threat implementation (`steerstack replay --verify`)."""

    header: Header
    implementation: str  # its name in the `steerstack.threats` entry-point group
    version: str
    params: dict[str, Any]  # the ThreatParams it runs with, as in its TOML (services/threat/README.md)
    model_params: dict[str, Any] = {}  # the implementation's own [model] table
    model_sha256: str = ""  # of the model file it loaded ("": none)
    vehicle_profile: dict[str, float | int | str] = {}  # common.vehicle.VehicleProfile fields


# --- encoding ---------------------------------------------------------------

_encoder = msgspec.json.Encoder()


def encode(msg: msgspec.Struct) -> bytes:
    return _encoder.encode(msg)


_decoders: dict[type, msgspec.json.Decoder] = {}


def decode(data: bytes, type_: type[msgspec.Struct]):
    """Decode and validate; raises msgspec.ValidationError / DecodeError."""
    dec = _decoders.get(type_)
    if dec is None:
        dec = _decoders[type_] = msgspec.json.Decoder(type_)
    return dec.decode(data)


#: Every message type, by name (schemas export, recorder, replay).
MESSAGE_TYPES: dict[str, type[msgspec.Struct]] = {
    t.__name__: t
    for t in (
        VehicleState,
        PerceivedObstacles,
        GroundTruth,
        GlobalPath,
        PlanRequest,
        PlanReply,
        SdfTile,
        ThreatAssessment,
        EmergencyBrake,
        PlannerCommand,
        MissionRequest,
        MissionReply,
        MissionState,
        Trajectory,
        PlannerStatus,
        PlannerConfig,
        ThreatConfig,
    )
}


def json_schema(type_: type[msgspec.Struct]) -> dict:
    """JSON Schema with the root object inline (Foxglove does not follow a root $ref)."""
    schema = msgspec.json.schema(type_)
    ref = schema.get("$ref")
    if ref:
        name = ref.rsplit("/", 1)[-1]
        defs = schema.get("$defs", {})
        root = dict(defs[name])
        rest = {k: v for k, v in defs.items() if k != name}
        if rest:
            root["$defs"] = rest
        # Inner refs may point at the root itself: keep it reachable.
        root.setdefault("$defs", {})[name] = defs[name]
        schema = root
    schema["title"] = type_.__name__
    return schema
