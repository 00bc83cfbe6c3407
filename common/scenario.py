"""Scenario files: world, vehicle, start, mission, dynamic actors, noise; or a fleet sharing one world.

The format is documented in `scenarios/README.md`; this module is its
validator. Coordinates are ENU metres, headings radians. A file that does not
validate fails at load with the field path and the allowed range.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from common.config import ConfigError, load_toml, named_files, resolve_named
from common.lane_graph import RouteGraph
from common.schemas import TASK_DEFAULTS
from common.vehicle import VehicleProfile, load_vehicle

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"

Point = tuple[float, float]
Pos = Annotated[float, Meta(gt=0.0)]


class Circle(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    x: float
    y: float
    radius_m: Pos


class Polygon(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A simple polygon, vertices in order (either winding)."""

    points: list[Point]

    def __post_init__(self) -> None:
        if len(self.points) < 3:
            raise ValueError(f"a polygon needs >= 3 points, got {len(self.points)}")


class OccupancyGrid(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """An occupancy grid file (.npy of 0..1 or 0..255, or binary .pgm); row 0 is the south edge."""

    file: str  # relative to the scenario file
    resolution_m: Pos
    origin: Point  # ENU of the south-west corner of cell (0, 0)
    occupied_threshold: Annotated[float, Meta(gt=0.0, le=1.0)] = 0.5


class World(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax; outside is obstacle
    circles: list[Circle] = []
    polygons: list[Polygon] = []
    grid: OccupancyGrid | None = None
    graph: RouteGraph | None = None  # the site's lanes or aisles (the route_graph strategy)

    def __post_init__(self) -> None:
        xmin, ymin, xmax, ymax = self.bounds
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"bounds {self.bounds} must be (xmin, ymin, xmax, ymax) with xmax > xmin, ymax > ymin")


class Start(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    x: float
    y: float
    psi: float
    v: float = 0.0


class Task(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One task of a mission (`[[mission.tasks]]`); see scenarios/README.md for each kind's defaults.

    `waypoints` as [x, y] or [x, y, psi]: the goal pose (goto, park), the route (route) or the field's
    boundary ring (cover); a wait task has none. `context` / `strategy` "": the kind's default.
    """

    kind: Literal["goto", "route", "cover", "park", "wait"]
    waypoints: list[list[float]] = []
    directions: list[int] = []
    context: str = ""
    strategy: str = ""
    implement_width_m: Annotated[float, Meta(gt=0.0, le=100.0)] | None = None  # cover
    headland_m: Annotated[float, Meta(ge=0.0, le=200.0)] | None = None  # cover
    duration_s: Annotated[float, Meta(ge=0.0, le=3600.0)] = 0.0  # wait
    name: str = ""

    def __post_init__(self) -> None:
        if self.kind == "wait":
            if self.waypoints:
                raise ValueError("a wait task has no waypoints")
            return
        if not self.waypoints:
            raise ValueError(f"a {self.kind} task needs waypoints")
        if self.kind in ("goto", "park") and len(self.waypoints) != 1:
            raise ValueError(f"a {self.kind} task has one goal pose, got {len(self.waypoints)} waypoints")
        if self.kind == "park" and len(self.waypoints[0]) != 3:
            raise ValueError("a park task's goal needs a heading: [x, y, psi]")
        if self.kind == "cover" and self.implement_width_m is None:
            raise ValueError("a cover task needs implement_width_m")
        _check_waypoints(self.waypoints, self.directions, "waypoints")


class Mission(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Either one route (`waypoints`, `directions`, `strategy`) or a sequence of `tasks`.

    Waypoints as [x, y] or [x, y, psi]; `directions[i]` (+1/-1) is the leg ending at waypoint i.
    `context` is the default mission context of every task that names none.
    """

    waypoints: list[list[float]] = []
    directions: list[int] = []
    context: str = "open_area_following"
    strategy: str = "waypoints"
    tasks: list[Task] = []

    def __post_init__(self) -> None:
        if self.tasks and self.waypoints:
            raise ValueError("mission: give waypoints (one route) or tasks, not both")
        if not self.tasks and not self.waypoints:
            raise ValueError("mission.waypoints must not be empty (or give mission.tasks)")
        _check_waypoints(self.waypoints, self.directions, "mission.waypoints")

    def task_list(self) -> list[Task]:
        """The mission as tasks: a plain route is one `route` task."""
        if self.tasks:
            return list(self.tasks)
        return [Task(kind="route", waypoints=self.waypoints, directions=self.directions, strategy=self.strategy)]

    def final_context(self) -> str:
        """The mission context of the last task that drives (what the vehicle arrives in)."""
        for t in reversed(self.task_list()):
            if t.kind != "wait":
                return t.context or TASK_DEFAULTS[t.kind][1] or self.context
        return self.context

    def goal(self) -> list[float] | None:
        """The last waypoint the mission drives to (None: only waits)."""
        return next((t.waypoints[-1] for t in reversed(self.task_list()) if t.waypoints and t.kind != "cover"),
                    None)


def _check_waypoints(waypoints: list[list[float]], directions: list[int], where: str) -> None:
    for i, w in enumerate(waypoints):
        if len(w) not in (2, 3):
            raise ValueError(f"{where}[{i}] must be [x, y] or [x, y, psi], got {w}")
    if directions and len(directions) != len(waypoints):
        raise ValueError(f"directions has {len(directions)} entries, {where} {len(waypoints)}")
    for i, d in enumerate(directions):
        if d not in (1, -1):
            raise ValueError(f"directions[{i}]={d} must be +1 or -1")


class ActorStop(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """An actor comes to rest at path point `at` (an inner point), waits `pause_s`, then goes on."""

    at: Annotated[int, Meta(ge=1)]  # index into the actor's path
    pause_s: Annotated[float, Meta(ge=0.0, le=3600.0)] = 0.0


LegSpeed = Annotated[float, Meta(gt=0.0, le=30.0)]
Rate = Annotated[float, Meta(gt=0.0, le=20.0)]


class Actor(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A scripted dynamic actor moving along `path` at `speed_mps` from `start_time_s`.

    Motion beyond one constant speed (services/vehicle_sim/actors.py): `speeds_mps` one per leg,
    `accel_mps2` / `decel_mps2` to reach a new speed smoothly (None: at once), `stops` to rest and pause
    at inner points; with `decel_mps2` the actor also comes smoothly to rest at the end of its path.
    """

    id: str
    kind: Literal["pedestrian", "vehicle", "animal", "other"]
    radius_m: Pos
    path: list[Point]
    speed_mps: Annotated[float, Meta(ge=0.0, le=30.0)]
    start_time_s: Annotated[float, Meta(ge=0.0)] = 0.0
    loop: bool = False
    # Seeds may jitter the start time by up to this much (evaluation).
    start_jitter_s: Annotated[float, Meta(ge=0.0)] = 0.0
    # Also hold the actor until the true vehicle footprint comes within this distance of it
    # (m), so a crossing happens in front of the vehicle however long the stack took to start.
    trigger_distance_m: Annotated[float, Meta(gt=0.0, le=100.0)] | None = None
    speeds_mps: list[LegSpeed] = []  # one per leg (path[i] to path[i + 1]); [] = speed_mps on every leg
    accel_mps2: Rate | None = None  # speed rises at this rate (from rest, to a faster leg); None: at once
    decel_mps2: Rate | None = None  # speed falls at this rate, ahead of a slower leg, a stop, the end; None: at once
    stops: list[ActorStop] = []

    def __post_init__(self) -> None:
        if len(self.path) < 1:
            raise ValueError(f"actor {self.id!r}: path needs at least one point")
        legs = len(self.path) - 1 + (1 if self.loop and len(self.path) > 1 else 0)
        if self.speeds_mps and len(self.speeds_mps) != legs:
            raise ValueError(f"actor {self.id!r}: speeds_mps has {len(self.speeds_mps)} entries, the path has "
                             f"{legs} legs (one speed per leg)")
        if self.loop and (self.accel_mps2 is not None or self.decel_mps2 is not None or self.stops):
            raise ValueError(f"actor {self.id!r}: accel_mps2, decel_mps2 and stops are not allowed with loop = true")
        last = 0
        for i, stop in enumerate(self.stops):
            if not last < stop.at <= len(self.path) - 2:
                raise ValueError(f"actor {self.id!r}: stops[{i}].at = {stop.at} out of range: an inner path point "
                                 f"after the previous stop, {last + 1}..{len(self.path) - 2} (the path's end is "
                                 "always a stop)")
            last = stop.at


class Noise(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Localization noise. `indoor` ~0.1 m; `gnss` 1-3 m with a slowly drifting bias."""

    profile: Literal["none", "indoor", "gnss", "custom"] = "none"
    sigma_xy_m: Annotated[float, Meta(ge=0.0, le=10.0)] = 0.0
    sigma_psi_rad: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.0
    sigma_v_mps: Annotated[float, Meta(ge=0.0, le=2.0)] = 0.0
    bias_xy_m: Annotated[float, Meta(ge=0.0, le=10.0)] = 0.0
    bias_tau_s: Annotated[float, Meta(gt=0.0)] = 30.0
    perception_sigma_m: Annotated[float, Meta(ge=0.0, le=2.0)] = 0.0


class Perception(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    range_m: Annotated[float, Meta(gt=0.0, le=200.0)] = 20.0
    rate_hz: Annotated[float, Meta(gt=0.0, le=50.0)] = 10.0
    # An actor hidden behind the static world (no line of sight from the sensor) is not perceived.
    occlusion: bool = False
    # The sensor sits this far ahead of the rear axle along the heading (m): range and line of sight start there.
    sensor_forward_m: Annotated[float, Meta(ge=-20.0, le=20.0)] = 0.0


NonNeg = Annotated[float, Meta(ge=0.0)]


class Criteria(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What a closed-loop run of the scenario must achieve (`steerstack evaluate`; the `[criteria]` table).

    Always: the expected outcome, no collision, no false completion; every limit below is optional.
    A scenario file with a `[criteria]` table is in the evaluation suite.
    """

    what: str = "complete without collision or false completion"  # one line: what the scenario tests
    outcome: Literal["completed", "failed", "timeout"] = "completed"
    max_final_position_error_m: NonNeg | None = None  # the true rear axle at rest (planner + localization error)
    max_estimate_position_error_m: NonNeg | None = None  # the planner's own estimate at rest (its error alone)
    max_final_heading_error_rad: NonNeg | None = None
    max_rms_deviation_m: NonNeg | None = None
    max_path_deviation_m: NonNeg | None = None
    max_overshoot_m: NonNeg | None = None
    max_terminal_steer_reversals: Annotated[int, Meta(ge=0)] | None = None
    expect_ebrake: bool = False  # the run must raise the emergency brake
    extra_seeds: Annotated[int, Meta(ge=0, le=100)] = 0  # more seeds than the suite's (random worlds)


VehicleId = Annotated[str, Meta(pattern=r"^[A-Za-z0-9_\-]+$")]  # a key chunk (common/keys.py)


class FleetVehicle(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One vehicle of a fleet scenario (`[[fleet]]`): its own start, mission and profile in the shared world.

    `actors` are scripted actors this vehicle meets: its simulator runs them in its own view (scenarios/README.md).
    """

    id: VehicleId
    start: Start
    mission: Mission
    vehicle: str = ""  # profile; "": the scenario's `vehicle`
    actors: list[Actor] = []


class Scenario(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One vehicle's scenario, or with `fleet` a shared world whose vehicles each have a start and mission.

    A fleet scenario has no top-level `start` / `mission` / `actors`; `for_vehicle(id)` gives each vehicle's
    single-vehicle view (what every service and the evaluator understand).
    """

    name: str
    world: World
    vehicle: str = ""  # profile name (common/vehicles) or a path to a profile TOML; required without a fleet
    start: Start | None = None  # required without a fleet
    mission: Mission | None = None  # required without a fleet
    description: str = ""
    actors: list[Actor] = []
    fleet: list[FleetVehicle] = []
    noise: Noise = Noise()
    perception: Perception = Perception()
    time_limit_s: Annotated[float, Meta(gt=0.0, le=3600.0)] = 120.0
    sdf_resolution_m: Annotated[float, Meta(ge=0.02, le=1.0)] = 0.2
    sdf_size_cells: Annotated[int, Meta(ge=16, le=1024)] = 200
    inflation_m: Annotated[float, Meta(ge=0.0, le=10.0)] = 0.5
    criteria: Criteria | None = None  # None: not in the evaluation suite; judged by Criteria()'s defaults
    # Where the scenario file lives (set by load_scenario; resolves grid files).
    source: str = ""

    def __post_init__(self) -> None:
        if not self.fleet:
            for what, value in (("vehicle", self.vehicle), ("start", self.start), ("mission", self.mission)):
                if not value:
                    raise ValueError(f"{what} is required (or give each vehicle its own in [[fleet]] entries)")
            return
        for what, value in (("start", self.start), ("mission", self.mission), ("actors", self.actors)):
            if value:
                raise ValueError(f"a fleet scenario gives each vehicle its own {what} in its [[fleet]] entry; "
                                 f"drop the top-level {what}")
        seen: set[str] = set()
        for i, entry in enumerate(self.fleet):
            if entry.id in seen:
                raise ValueError(f"fleet[{i}].id {entry.id!r} names a vehicle twice")
            seen.add(entry.id)
            if not (entry.vehicle or self.vehicle):
                raise ValueError(f"fleet[{i}].vehicle: no profile (give it, or the top-level vehicle)")

    def vehicle_ids(self) -> list[str]:
        """The fleet's vehicle ids in file order ([] for a single-vehicle scenario)."""
        return [entry.id for entry in self.fleet]

    def for_vehicle(self, vehicle: str) -> Scenario:
        """This vehicle's single-vehicle view: its start, mission, profile and actors in the shared world.

        A single-vehicle scenario is every vehicle's view (each vehicle gets the same start and mission).
        """
        if not self.fleet:
            return self
        entry = next((e for e in self.fleet if e.id == vehicle), None)
        if entry is None:
            raise ConfigError(f"vehicle {vehicle!r} is not in the fleet of scenario {self.name!r} "
                              f"(its vehicles: {', '.join(self.vehicle_ids())})")
        return msgspec.structs.replace(self, vehicle=entry.vehicle or self.vehicle, start=entry.start,
                                       mission=entry.mission, actors=list(entry.actors), fleet=[])

    def vehicle_profile(self) -> VehicleProfile:
        ref = self.vehicle
        if ref.endswith(".toml") and self.source:
            ref = str(Path(self.source).parent / ref)
        return load_vehicle(ref)


NOISE_PRESETS = {
    "none": dict(sigma_xy_m=0.0, sigma_psi_rad=0.0, sigma_v_mps=0.0, bias_xy_m=0.0),
    "indoor": dict(sigma_xy_m=0.03, sigma_psi_rad=0.01, sigma_v_mps=0.01, bias_xy_m=0.05),
    "gnss": dict(sigma_xy_m=0.3, sigma_psi_rad=0.02, sigma_v_mps=0.05, bias_xy_m=1.5),
}


def available() -> list[str]:
    """The single-vehicle scenarios in scenarios/ (fleet scenarios: `fleet_available()`)."""
    return [name for name in named_files(SCENARIO_DIR) if not _is_fleet_file(SCENARIO_DIR / f"{name}.toml")]


def fleet_available() -> list[str]:
    """The fleet scenarios in scenarios/ (a file with `[[fleet]]` entries)."""
    return [name for name in named_files(SCENARIO_DIR) if _is_fleet_file(SCENARIO_DIR / f"{name}.toml")]


def _is_fleet_file(path: Path) -> bool:
    try:
        return "fleet" in tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError):
        return False  # load_scenario names what is wrong with it


def suite() -> list[str]:
    """The evaluation suite: every scenario in scenarios/ that states its pass criteria."""
    return [name for name in available() if load_scenario(name).criteria is not None]


def fleet_suite() -> list[str]:
    """The fleet evaluation suite (benchmarks/fleet_closed_loop.py): every fleet scenario with criteria."""
    return [name for name in fleet_available() if load_scenario(name).criteria is not None]


def resolve_path(name_or_path: str | Path) -> Path:
    return resolve_named(name_or_path, SCENARIO_DIR, "scenario")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load by name (`warehouse_aisle`) or path; applies the noise preset and checks the vehicle."""
    path = resolve_path(name_or_path)
    sc = load_toml(path, Scenario)
    noise = sc.noise
    if noise.profile in NOISE_PRESETS:
        noise = msgspec.structs.replace(noise, **NOISE_PRESETS[noise.profile])
    sc = msgspec.structs.replace(sc, noise=noise, source=str(path.resolve()))
    for view in [sc.for_vehicle(v) for v in sc.vehicle_ids()] or [sc]:
        view.vehicle_profile()  # fail at load if a profile is missing or invalid
    return sc


class WorldFile(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A map file for a service on a real vehicle: just the `[world]` table of the scenario format."""

    world: World


def load_world(path: str | Path):
    """(World, its grid's occupancy or None) from a map file; a grid file is relative to the map file."""
    path = Path(path)
    world = load_toml(path, WorldFile).world
    return world, _grid_occupancy(world, path)


def load_grid(sc: Scenario):
    """The scenario world's occupancy grid (see `_grid_occupancy`); None if none."""
    return _grid_occupancy(sc.world, Path(sc.source) if sc.source else None)


def _grid_occupancy(world: World, source: Path | None):
    """The world's occupancy grid as a bool array (True = occupied), row 0 = south edge; None if none.

    One reading for every service: `.npy` holds occupancy (0..1 floats, or 0..255
    integers scaled by 1/255) with row 0 south; a binary `.pgm` (P5) is an image,
    top row north, dark = occupied (the map_server convention). A cell is occupied
    when its occupancy is >= `occupied_threshold`.
    """
    import numpy as np  # only scenarios with a grid need numpy here

    grid = world.grid
    if grid is None:
        return None
    path = source.parent / grid.file if source is not None else Path(grid.file)
    try:
        if path.suffix == ".npy":
            raw = np.load(path, allow_pickle=False)
            occupancy = raw / 255.0 if np.issubdtype(raw.dtype, np.integer) else raw.astype(float)
        elif path.suffix == ".pgm":
            occupancy = _read_pgm_occupancy(path)
        else:
            raise ConfigError(f"world.grid.file {grid.file!r}: expected a .npy or .pgm file")
    except (OSError, ValueError) as exc:
        raise ConfigError(f"world.grid.file {grid.file!r}: {exc}") from None
    if occupancy.ndim != 2 or occupancy.size == 0:
        raise ConfigError(f"world.grid.file {grid.file!r}: expected a 2-D array, got shape {occupancy.shape}")
    return occupancy >= grid.occupied_threshold


def _read_pgm_occupancy(path: Path):
    import numpy as np

    data = path.read_bytes()
    fields: list[bytes] = []
    pos = 0
    while len(fields) < 4:  # magic, width, height, maxval; '#' starts a comment
        while data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while not data[end : end + 1].isspace():
            end += 1
        fields.append(data[pos:end])
        pos = end
    if fields[0] != b"P5":
        raise ValueError(f"not a binary PGM (magic {fields[0]!r}, expected b'P5')")
    width, height, maxval = (int(f) for f in fields[1:])
    dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
    pixels = np.frombuffer(data, dtype=dtype, count=width * height, offset=pos + 1).reshape(height, width)
    return 1.0 - pixels[::-1].astype(float) / maxval
