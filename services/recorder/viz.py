"""Foxglove visualization topics derived from the raw traffic, as Foxglove SDK messages.

- `viz/{vehicle}/scene`: `foxglove.SceneUpdate` with the footprint (a cube at
  the localization pose, and the ground-truth outline as a line loop), the
  chosen trajectory and the global path (line strips), and the perceived
  obstacles (cylinders);
- `viz/{vehicle}/sdf`: `foxglove.Grid` of the latest SDF tile (one FLOAT32
  field `cost`, 0 free .. 1 obstacle).

The messages are `foxglove.messages` types: the SDK encodes them (protobuf)
and gives their schema, so the recorder's MCAP file and `steerstack view`'s
WebSocket server carry exactly what Foxglove's own SDK would.

Candidate rollouts are not on the wire (PlannerStatus carries their costs, not
their geometry), so the scene has no candidates.

Grid layout: Foxglove lays grid row 0 at the pose origin and rows along +y; an
SdfTile has row 0 on the north edge (paper VI-A). The rows are flipped so the
grid's row 0 is the south edge, and the pose (identity orientation) is the
south-west corner (center_x - cols*r/2, center_y - rows*r/2).

Everything is in frame `map` (ENU), stamped with the receive time. The
footprint is the one given for the vehicle (a fleet scenario's profile), else
the default one, until the vehicle's PlannerConfig (its vehicle profile) names
its own. `Visualizer` is pure: raw samples in, SDK messages
out, at most `max_rate_hz` per vehicle and topic; no Zenoh here.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import msgspec
import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    CylinderPrimitive,
    Duration,
    Grid,
    LinePrimitive,
    LinePrimitiveLineType,
    PackedElementField,
    PackedElementFieldNumericType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector2,
    Vector3,
)

from common import keys, wire
from common.schemas import GlobalPath, GroundTruth, PerceivedObstacles, PlannerConfig, SdfTile, Trajectory, VehicleState
from common.vehicle import VehicleProfile

FRAME_ID = "map"
VIZ_ROOT = "viz"
SCENE_SCHEMA = "foxglove.SceneUpdate"
GRID_SCHEMA = "foxglove.Grid"


class FootprintBox(NamedTuple):
    """The vehicle rectangle in the rear-axle frame (common.vehicle's footprint)."""

    length_m: float
    width_m: float
    rear_overhang_m: float
    height_m: float = 1.0  # drawn height only

    @classmethod
    def of(cls, profile: VehicleProfile) -> FootprintBox:
        return cls(profile.length_m, profile.width_m, profile.rear_overhang_m)


#: Used when the recording has no scenario and the vehicle has published no PlannerConfig.
DEFAULT_FOOTPRINT = FootprintBox(length_m=2.0, width_m=1.0, rear_overhang_m=0.5)

_VEHICLE = (0.2, 0.45, 0.9, 0.8)
_TRUTH = (0.1, 0.1, 0.1, 1.0)
_TRAJECTORY = (0.1, 0.8, 0.2, 1.0)
_PATH = (0.3, 0.3, 1.0, 0.7)
_OBSTACLE = (1.0, 0.5, 0.0, 0.8)


class VizMessage(NamedTuple):
    topic: str
    message: SceneUpdate | Grid
    log_ns: int


_INPUTS = {
    (keys.STATE.service, keys.STATE.topic): ("state", VehicleState),
    (keys.GROUND_TRUTH.service, keys.GROUND_TRUTH.topic): ("truth", GroundTruth),
    (keys.TRAJECTORY.service, keys.TRAJECTORY.topic): ("trajectory", Trajectory),
    (keys.PATH.service, keys.PATH.topic): ("path", GlobalPath),
    (keys.OBSTACLES.service, keys.OBSTACLES.topic): ("obstacles", PerceivedObstacles),
    (keys.SDF.service, keys.SDF.topic): ("sdf", SdfTile),
}
_INPUTS_BY_NAME = {name: type_ for name, type_ in _INPUTS.values()}
_SCENE_INPUTS = ("state", "truth", "trajectory", "path", "obstacles")
_CONFIG = (keys.PLANNER_CONFIG.service, keys.PLANNER_CONFIG.topic)


def scene_topic(vehicle: str) -> str:
    return f"{VIZ_ROOT}/{vehicle}/scene"


def grid_topic(vehicle: str) -> str:
    return f"{VIZ_ROOT}/{vehicle}/sdf"


class _ProfileBox(msgspec.Struct):
    """The footprint fields of a PlannerConfig's vehicle profile (the rest is skipped)."""

    length_m: float
    width_m: float
    rear_overhang_m: float


def footprint_of(config: PlannerConfig) -> FootprintBox | None:
    """The footprint a vehicle's published configuration gives, or None when its profile lacks one."""
    try:
        box = msgspec.convert(config.vehicle_profile, _ProfileBox)
    except msgspec.ValidationError:
        return None
    if min(box.length_m, box.width_m) <= 0.0 or not 0.0 <= box.rear_overhang_m <= box.length_m:
        return None
    return FootprintBox(box.length_m, box.width_m, box.rear_overhang_m)


class _VehicleViz:
    """Latest raw payload per input (decoded only when a viz message is due)."""

    def __init__(self, footprint: FootprintBox) -> None:
        self.footprint = footprint
        self.pending: dict[str, tuple[str, bytes]] = {}  # input -> (key, newest payload) not yet drawn
        self.decoded: dict[str, msgspec.Struct] = {}  # input -> last drawn message
        self.last_scene_ns: int | None = None
        self.last_grid_ns: int | None = None


def _decode(key: str, payload: bytes, type_: type[msgspec.Struct]) -> msgspec.Struct | None:
    try:
        return wire.decode_for_key(key, payload, type_)
    except wire.DECODE_ERRORS:
        return None  # a rejected sample is still recorded raw; it just draws nothing


class Visualizer:
    """Raw samples in (`observe`), Foxglove messages out, at most `max_rate_hz` per vehicle and topic."""

    def __init__(self, footprint: FootprintBox = DEFAULT_FOOTPRINT, max_rate_hz: float = 10.0,
                 footprints: dict[str, FootprintBox] | None = None) -> None:
        if not 0.0 < max_rate_hz <= 100.0:
            raise ValueError(f"max_rate_hz={max_rate_hz} must be in (0, 100]")
        self.footprint = footprint  # a vehicle's until its PlannerConfig names its own
        self.footprints = dict(footprints or {})  # by vehicle, before `footprint` (a fleet scenario's profiles)
        self.min_interval_ns = round(1e9 / max_rate_hz)
        self._vehicles: dict[str, _VehicleViz] = {}

    def observe(self, key: str, payload: bytes, log_ns: int) -> list[VizMessage]:
        """Note one raw sample; returns the viz messages now due (often none)."""
        parsed = keys.parse(key)
        if parsed is None:
            return []
        vehicle, service, topic = parsed
        v = self._vehicles.get(vehicle)
        if (service, topic) == _CONFIG:
            config = _decode(key, payload, PlannerConfig)
            box = footprint_of(config) if config is not None else None
            if box is not None:
                if v is None:
                    v = self._vehicles[vehicle] = _VehicleViz(box)
                v.footprint = box
            return []
        entry = _INPUTS.get((service, topic))
        if entry is not None:
            if v is None:
                v = self._vehicles[vehicle] = _VehicleViz(self.footprints.get(vehicle, self.footprint))
            v.pending[entry[0]] = (key, payload)
        if v is None:
            return []
        out = []
        if "sdf" in v.pending and self._due(v.last_grid_ns, log_ns):
            tile = _decode(*v.pending.pop("sdf"), SdfTile)
            if tile is not None:
                v.last_grid_ns = log_ns
                out.append(VizMessage(grid_topic(vehicle), sdf_grid(tile, log_ns), log_ns))
        if any(name in v.pending for name in _SCENE_INPUTS) and self._due(v.last_scene_ns, log_ns):
            for name in _SCENE_INPUTS:
                raw = v.pending.pop(name, None)
                msg = None if raw is None else _decode(*raw, _INPUTS_BY_NAME[name])
                if msg is not None:
                    v.decoded[name] = msg
            v.last_scene_ns = log_ns
            out.append(VizMessage(scene_topic(vehicle), scene_update(v.decoded, v.footprint, log_ns), log_ns))
        return out

    def _due(self, last_ns: int | None, now_ns: int) -> bool:
        return last_ns is None or now_ns - last_ns >= self.min_interval_ns


# --- the messages ----------------------------------------------------------------------


def timestamp(ns: int) -> Timestamp:
    ns = max(ns, 0)  # Foxglove times are unsigned
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _color(rgba: tuple[float, float, float, float]) -> Color:
    r, g, b, a = rgba
    return Color(r=r, g=g, b=b, a=a)


def _yaw(psi: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(psi / 2), w=math.cos(psi / 2))


def _pose(x: float, y: float, z: float, psi: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=x, y=y, z=z), orientation=_yaw(psi))


def _entity(entity_id: str, stamp: Timestamp, **primitives) -> SceneEntity:
    # Lifetime zero: the entity stays until the next update replaces it (same id on the topic).
    return SceneEntity(timestamp=stamp, frame_id=FRAME_ID, id=entity_id, lifetime=Duration(sec=0, nsec=0),
                       frame_locked=False, **primitives)


def _line(kind: LinePrimitiveLineType, xs, ys, thickness_m: float, rgba, z_m: float = 0.05) -> LinePrimitive:
    return LinePrimitive(
        type=kind, pose=_pose(0.0, 0.0, 0.0), thickness=thickness_m, scale_invariant=False,
        points=[Point3(x=float(x), y=float(y), z=z_m) for x, y in zip(xs, ys)], color=_color(rgba),
    )


def footprint_centre(box: FootprintBox, x: float, y: float, psi: float) -> tuple[float, float]:
    """The footprint's centre: (length/2 - rear_overhang) ahead of the rear axle at (x, y), heading psi."""
    ahead = box.length_m / 2 - box.rear_overhang_m
    return x + ahead * math.cos(psi), y + ahead * math.sin(psi)


def footprint_cube(box: FootprintBox, x: float, y: float, psi: float) -> CubePrimitive:
    cx, cy = footprint_centre(box, x, y, psi)
    return CubePrimitive(pose=_pose(cx, cy, box.height_m / 2, psi),
                         size=Vector3(x=box.length_m, y=box.width_m, z=box.height_m), color=_color(_VEHICLE))


def footprint_outline(box: FootprintBox, x: float, y: float, psi: float) -> tuple[list[float], list[float]]:
    """World corners of the footprint, counter-clockwise from rear right."""
    c, s = math.cos(psi), math.sin(psi)
    r, f, h = -box.rear_overhang_m, box.length_m - box.rear_overhang_m, box.width_m / 2
    corners = [(r, -h), (f, -h), (f, h), (r, h)]
    return [x + c * cx - s * cy for cx, cy in corners], [y + s * cx + c * cy for cx, cy in corners]


def scene_update(latest: dict[str, msgspec.Struct], box: FootprintBox, log_ns: int) -> SceneUpdate:
    """One vehicle's scene from the latest decoded inputs (`state`, `truth`, `trajectory`, `path`, `obstacles`)."""
    stamp = timestamp(log_ns)
    entities = []
    state = latest.get("state")
    if state is not None:
        entities.append(_entity("footprint", stamp, cubes=[footprint_cube(box, state.x, state.y, state.psi)]))
    truth = latest.get("truth")
    if truth is not None:
        xs, ys = footprint_outline(box, truth.x, truth.y, truth.psi)
        loop = _line(LinePrimitiveLineType.LineLoop, xs, ys, 0.04, _TRUTH, 0.02)
        entities.append(_entity("footprint_truth", stamp, lines=[loop]))
    trajectory = latest.get("trajectory")
    if trajectory is not None:
        strip = _line(LinePrimitiveLineType.LineStrip, trajectory.x, trajectory.y, 0.08, _TRAJECTORY)
        entities.append(_entity("trajectory", stamp, lines=[strip]))
    path = latest.get("path")
    if path is not None:
        strip = _line(LinePrimitiveLineType.LineStrip, path.x, path.y, 0.05, _PATH, 0.01)
        entities.append(_entity("global_path", stamp, lines=[strip]))
    obstacles = latest.get("obstacles")
    if obstacles is not None:
        cylinders = [
            CylinderPrimitive(pose=_pose(o.x, o.y, 0.5), size=Vector3(x=2 * o.radius_m, y=2 * o.radius_m, z=1.0),
                              bottom_scale=1.0, top_scale=1.0, color=_color(_OBSTACLE))
            for o in obstacles.obstacles
        ]
        entities.append(_entity("obstacles", stamp, cylinders=cylinders))
    return SceneUpdate(entities=entities)


def sdf_grid(tile: SdfTile, log_ns: int) -> Grid:
    """The tile's present (frame 0) as a foxglove.Grid: rows flipped to south-first, pose at the south-west corner.
    (A decoded tile holds exactly frames * rows * cols float32 cells: common.schemas checks it.)"""
    cells = np.frombuffer(tile.data, dtype="<f4").reshape(tile.frames, tile.rows, tile.cols)[0]
    half_w, half_h = tile.cols * tile.resolution_m / 2, tile.rows * tile.resolution_m / 2
    return Grid(
        timestamp=timestamp(log_ns),
        frame_id=FRAME_ID,
        pose=_pose(tile.center_x - half_w, tile.center_y - half_h, 0.0),
        column_count=tile.cols,
        cell_size=Vector2(x=tile.resolution_m, y=tile.resolution_m),
        row_stride=tile.cols * 4,
        cell_stride=4,
        fields=[PackedElementField(name="cost", offset=0, type=PackedElementFieldNumericType.Float32)],
        data=cells[::-1].tobytes(),
    )
