"""Foxglove visualization topics derived from the raw traffic (issue 4).

The recorder writes, beside the raw `fleet/**` channels, Foxglove's well-known
schemas so a recording opens in Foxglove's 3D panel without a plugin:

- `viz/{vehicle}/scene`: `foxglove.SceneUpdate` with the footprint (a cube at
  the localization pose, and the ground-truth outline as a line loop), the
  chosen trajectory and the global path (line strips), and the perceived
  obstacles (cylinders);
- `viz/{vehicle}/sdf`: `foxglove.Grid` of the latest SDF tile (one FLOAT32
  field `cost`, 0 free .. 1 obstacle).

Candidate rollouts are not on the wire (PlannerStatus carries their costs, not
their geometry), so the scene has no candidates.

Grid layout: Foxglove lays grid row 0 at the pose origin and rows along +y; an
SdfTile has row 0 on the north edge (paper VI-A). The rows are flipped so the
grid's row 0 is the south edge, and the pose (identity orientation) is the
south-west corner (center_x - cols*r/2, center_y - rows*r/2).

Everything is in frame `map` (ENU), stamped with the receive time. The
message types are msgspec Structs named and shaped as in Foxglove's schemas
(github.com/foxglove/schemas, `schemas/jsonschema/`); `json_schema` turns a
type into the fully inline JSON Schema Foxglove's reader takes (it follows no
`$ref` and wants one `type` per field). `Visualizer` is pure: raw samples in,
viz messages out, at most `max_rate_hz` per vehicle and topic.
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple

import msgspec
import numpy as np
from msgspec import Meta

from common import keys, schemas
from common.schemas import GlobalPath, GroundTruth, PerceivedObstacles, SdfTile, Trajectory, VehicleState
from common.vehicle import VehicleProfile

FRAME_ID = "map"
SCENE_SCHEMA = "foxglove.SceneUpdate"
GRID_SCHEMA = "foxglove.Grid"
VIZ_ROOT = "viz"

_NUMERIC_FLOAT32 = 7  # foxglove.NumericType.FLOAT32
_LINE_STRIP, _LINE_LOOP = 0, 1  # foxglove.LineType


def _enum(title: str, names: tuple[str, ...]) -> Meta:
    """An integer enum the way Foxglove's schemas declare it (oneOf of titled constants)."""
    return Meta(
        ge=0,
        le=len(names) - 1,
        extra_json_schema={"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]},
    )


# --- Foxglove message types (field names and nesting as in Foxglove's schemas) ---


class Time(msgspec.Struct, frozen=True):
    sec: Annotated[int, Meta(ge=0)]
    nsec: Annotated[int, Meta(ge=0, le=999_999_999)]

    @classmethod
    def from_ns(cls, ns: int) -> Time:
        return cls(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


class Duration(msgspec.Struct, frozen=True):
    sec: int
    nsec: Annotated[int, Meta(ge=0, le=999_999_999)]


class Vector2(msgspec.Struct, frozen=True):
    x: float
    y: float


class Vector3(msgspec.Struct, frozen=True):
    x: float
    y: float
    z: float


class Point3(msgspec.Struct, frozen=True):
    x: float
    y: float
    z: float


class Quaternion(msgspec.Struct, frozen=True):
    x: float
    y: float
    z: float
    w: float

    @classmethod
    def yaw(cls, psi: float) -> Quaternion:
        return cls(x=0.0, y=0.0, z=math.sin(psi / 2), w=math.cos(psi / 2))


IDENTITY = Quaternion(0.0, 0.0, 0.0, 1.0)


class Pose(msgspec.Struct, frozen=True):
    position: Vector3
    orientation: Quaternion


ORIGIN = Pose(Vector3(0.0, 0.0, 0.0), IDENTITY)


class Color(msgspec.Struct, frozen=True):
    r: float
    g: float
    b: float
    a: float


class KeyValuePair(msgspec.Struct, frozen=True):
    key: str
    value: str


class ArrowPrimitive(msgspec.Struct, frozen=True):
    pose: Pose
    shaft_length: float
    shaft_diameter: float
    head_length: float
    head_diameter: float
    color: Color


class CubePrimitive(msgspec.Struct, frozen=True):
    pose: Pose  # centre of the cube
    size: Vector3
    color: Color


class SpherePrimitive(msgspec.Struct, frozen=True):
    pose: Pose
    size: Vector3  # diameters
    color: Color


class CylinderPrimitive(msgspec.Struct, frozen=True):
    pose: Pose  # centre; flat faces perpendicular to z
    size: Vector3  # bounding box
    bottom_scale: float
    top_scale: float
    color: Color


class LinePrimitive(msgspec.Struct, frozen=True):
    type: Annotated[int, _enum("foxglove.LineType", ("LINE_STRIP", "LINE_LOOP", "LINE_LIST"))]
    pose: Pose
    thickness: float
    scale_invariant: bool
    points: list[Point3]
    color: Color
    colors: list[Color]
    indices: list[Annotated[int, Meta(ge=0)]]


class TriangleListPrimitive(msgspec.Struct, frozen=True):
    pose: Pose
    points: list[Point3]
    color: Color
    colors: list[Color]
    indices: list[Annotated[int, Meta(ge=0)]]


class TextPrimitive(msgspec.Struct, frozen=True):
    pose: Pose
    billboard: bool
    font_size: float
    scale_invariant: bool
    color: Color
    text: str


class ModelPrimitive(msgspec.Struct, frozen=True):
    pose: Pose
    scale: Vector3
    color: Color
    override_color: bool
    url: str
    media_type: str
    data: bytes


class SceneEntity(msgspec.Struct, frozen=True):
    timestamp: Time
    frame_id: str
    id: str  # replaces the prior entity with the same id on the topic
    lifetime: Duration  # zero: until replaced
    frame_locked: bool
    metadata: list[KeyValuePair]
    arrows: list[ArrowPrimitive]
    cubes: list[CubePrimitive]
    spheres: list[SpherePrimitive]
    cylinders: list[CylinderPrimitive]
    lines: list[LinePrimitive]
    triangles: list[TriangleListPrimitive]
    texts: list[TextPrimitive]
    models: list[ModelPrimitive]


class SceneEntityDeletion(msgspec.Struct, frozen=True):
    timestamp: Time
    type: Annotated[int, _enum("foxglove.SceneEntityDeletionType", ("MATCHING_ID", "ALL"))]
    id: str


class SceneUpdate(msgspec.Struct, frozen=True):
    deletions: list[SceneEntityDeletion]
    entities: list[SceneEntity]


_NUMERIC_TYPES = ("UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32", "FLOAT32", "FLOAT64")


class PackedElementField(msgspec.Struct, frozen=True):
    name: str
    offset: Annotated[int, Meta(ge=0)]
    type: Annotated[int, _enum("foxglove.NumericType", _NUMERIC_TYPES)]


class Grid(msgspec.Struct, frozen=True):
    timestamp: Time
    frame_id: str
    pose: Pose  # the corner of cell (row 0, col 0); rows go along +y
    column_count: Annotated[int, Meta(ge=0)]
    cell_size: Vector2
    row_stride: Annotated[int, Meta(ge=0)]  # bytes
    cell_stride: Annotated[int, Meta(ge=0)]  # bytes
    fields: list[PackedElementField]
    data: bytes  # base64 in JSON (msgspec's bytes encoding, Foxglove's contentEncoding)


#: The Foxglove schema name of each type the recorder writes.
VIZ_TYPES: dict[str, type[msgspec.Struct]] = {SCENE_SCHEMA: SceneUpdate, GRID_SCHEMA: Grid}
_TIME_TITLES = {"Time": "time", "Duration": "duration"}


# --- JSON Schema the way Foxglove reads it ---------------------------------------


def _inline(node, defs: dict, titles: dict[str, str], depth: int = 0):
    """Replace every `$ref` by its definition; nullable unions by their non-null type;
    untyped enums get their type (Foxglove's reader wants one `type` per field)."""
    if depth > 32:
        raise ValueError("schema nests deeper than 32 levels (a recursive type?)")
    if isinstance(node, list):
        return [_inline(n, defs, titles, depth + 1) for n in node]
    if not isinstance(node, dict):
        return node
    ref = node.get("$ref")
    if ref is not None:
        name = ref.rsplit("/", 1)[-1]
        body = {k: v for k, v in node.items() if k != "$ref"}
        target = {**defs[name], **body}
        target["title"] = titles.get(name, target.get("title", name))
        return _inline(target, defs, titles, depth + 1)
    alternatives = node.get("anyOf")
    if alternatives is not None:
        others = [a for a in alternatives if a.get("type") != "null"]
        if len(others) == 1 and len(others) < len(alternatives):
            rest = {k: v for k, v in node.items() if k != "anyOf"}
            return _inline({**others[0], **rest}, defs, titles, depth + 1)
    out = {k: _inline(v, defs, titles, depth + 1) for k, v in node.items() if k != "$defs"}
    if "enum" in out and "type" not in out:
        kinds = {type(v) for v in out["enum"]}
        if kinds == {str}:
            out["type"] = "string"
        elif kinds <= {int}:
            out["type"] = "integer"
    return out


def json_schema(type_: type[msgspec.Struct], title: str, namespace: str = "") -> dict:
    """A fully inline JSON Schema of `type_` titled `title`; nested types are titled
    `namespace + class name` (Foxglove's `foxglove.Pose`, ...)."""
    raw = msgspec.json.schema(type_)
    defs = raw.get("$defs", {})
    titles = {name: _TIME_TITLES.get(name, namespace + name) for name in defs}
    root = _inline(raw, defs, titles)
    root["title"] = title
    return root


# --- deriving the viz messages -------------------------------------------------------


class FootprintBox(NamedTuple):
    """The vehicle rectangle in the rear-axle frame (common.vehicle's footprint)."""

    length_m: float
    width_m: float
    rear_overhang_m: float
    height_m: float = 1.0  # drawn height only

    @classmethod
    def of(cls, profile: VehicleProfile) -> FootprintBox:
        return cls(profile.length_m, profile.width_m, profile.rear_overhang_m)


#: Used when the recording has no scenario (or its vehicle profile does not load).
DEFAULT_FOOTPRINT = FootprintBox(length_m=2.0, width_m=1.0, rear_overhang_m=0.5)

_VEHICLE = Color(0.2, 0.45, 0.9, 0.8)
_TRUTH = Color(0.1, 0.1, 0.1, 1.0)
_TRAJECTORY = Color(0.1, 0.8, 0.2, 1.0)
_PATH = Color(0.3, 0.3, 1.0, 0.7)
_OBSTACLE = Color(1.0, 0.5, 0.0, 0.8)


class VizMessage(NamedTuple):
    topic: str
    schema_name: str
    data: bytes
    log_ns: int


_INPUTS = {
    (keys.STATE.service, keys.STATE.topic): ("state", VehicleState),
    (keys.GROUND_TRUTH.service, keys.GROUND_TRUTH.topic): ("truth", GroundTruth),
    (keys.TRAJECTORY.service, keys.TRAJECTORY.topic): ("trajectory", Trajectory),
    (keys.PATH.service, keys.PATH.topic): ("path", GlobalPath),
    (keys.OBSTACLES.service, keys.OBSTACLES.topic): ("obstacles", PerceivedObstacles),
    (keys.SDF.service, keys.SDF.topic): ("sdf", SdfTile),
}
_SCENE_INPUTS = ("state", "truth", "trajectory", "path", "obstacles")


def scene_topic(vehicle: str) -> str:
    return f"{VIZ_ROOT}/{vehicle}/scene"


def grid_topic(vehicle: str) -> str:
    return f"{VIZ_ROOT}/{vehicle}/sdf"


class _VehicleViz:
    """Latest raw payload per input (decoded only when a viz message is due)."""

    def __init__(self) -> None:
        self.pending: dict[str, bytes] = {}  # input -> newest payload not yet drawn
        self.decoded: dict[str, msgspec.Struct] = {}  # input -> last drawn message
        self.last_scene_ns: int | None = None
        self.last_grid_ns: int | None = None


def _decode(payload: bytes, type_: type[msgspec.Struct]) -> msgspec.Struct | None:
    try:
        return schemas.decode(payload, type_)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None  # a malformed sample is still recorded raw; it just draws nothing


class Visualizer:
    """Raw samples in (`observe`), Foxglove messages out, at most `max_rate_hz` per vehicle and topic."""

    def __init__(self, footprint: FootprintBox = DEFAULT_FOOTPRINT, max_rate_hz: float = 10.0) -> None:
        if not 0.0 < max_rate_hz <= 100.0:
            raise ValueError(f"max_rate_hz={max_rate_hz} must be in (0, 100]")
        self.footprint = footprint
        self.min_interval_ns = round(1e9 / max_rate_hz)
        self._vehicles: dict[str, _VehicleViz] = {}

    def observe(self, key: str, payload: bytes, log_ns: int) -> list[VizMessage]:
        """Note one raw sample; returns the viz messages now due (often none)."""
        parsed = keys.parse(key)
        if parsed is None:
            return []
        vehicle, service, topic = parsed
        v = self._vehicles.get(vehicle)
        entry = _INPUTS.get((service, topic))
        if entry is not None:
            if v is None:
                v = self._vehicles[vehicle] = _VehicleViz()
            v.pending[entry[0]] = payload
        if v is None:
            return []
        out = []
        if "sdf" in v.pending and self._due(v.last_grid_ns, log_ns):
            tile = _decode(v.pending.pop("sdf"), SdfTile)
            grid = sdf_grid(tile, log_ns) if tile is not None else None
            if grid is not None:
                v.last_grid_ns = log_ns
                out.append(VizMessage(grid_topic(vehicle), GRID_SCHEMA, msgspec.json.encode(grid), log_ns))
        if any(name in v.pending for name in _SCENE_INPUTS) and self._due(v.last_scene_ns, log_ns):
            for name in _SCENE_INPUTS:
                payload = v.pending.pop(name, None)
                msg = None if payload is None else _decode(payload, _INPUTS_BY_NAME[name])
                if msg is not None:
                    v.decoded[name] = msg
            v.last_scene_ns = log_ns
            update = scene_update(v.decoded, self.footprint, log_ns)
            out.append(VizMessage(scene_topic(vehicle), SCENE_SCHEMA, msgspec.json.encode(update), log_ns))
        return out

    def _due(self, last_ns: int | None, now_ns: int) -> bool:
        return last_ns is None or now_ns - last_ns >= self.min_interval_ns


_INPUTS_BY_NAME = {name: type_ for name, type_ in _INPUTS.values()}


def _entity(entity_id: str, stamp: Time, **primitives) -> SceneEntity:
    parts = {name: [] for name in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")}
    parts.update(primitives)
    return SceneEntity(
        timestamp=stamp, frame_id=FRAME_ID, id=entity_id, lifetime=Duration(0, 0), frame_locked=False, metadata=[],
        **parts,
    )


def _line(kind: int, xs, ys, thickness_m: float, color: Color, z_m: float = 0.05) -> LinePrimitive:
    return LinePrimitive(
        type=kind, pose=ORIGIN, thickness=thickness_m, scale_invariant=False,
        points=[Point3(float(x), float(y), z_m) for x, y in zip(xs, ys)], color=color, colors=[], indices=[],
    )


def footprint_cube(box: FootprintBox, x: float, y: float, psi: float) -> CubePrimitive:
    """The footprint rectangle as a cube: its centre sits (length/2 - rear_overhang) ahead of the rear axle."""
    ahead = box.length_m / 2 - box.rear_overhang_m
    centre = Vector3(x + ahead * math.cos(psi), y + ahead * math.sin(psi), box.height_m / 2)
    return CubePrimitive(
        pose=Pose(centre, Quaternion.yaw(psi)), size=Vector3(box.length_m, box.width_m, box.height_m), color=_VEHICLE
    )


def footprint_outline(box: FootprintBox, x: float, y: float, psi: float) -> tuple[list[float], list[float]]:
    """World corners of the footprint, counter-clockwise from rear right."""
    c, s = math.cos(psi), math.sin(psi)
    r, f, h = -box.rear_overhang_m, box.length_m - box.rear_overhang_m, box.width_m / 2
    corners = [(r, -h), (f, -h), (f, h), (r, h)]
    return [x + c * cx - s * cy for cx, cy in corners], [y + s * cx + c * cy for cx, cy in corners]


def scene_update(latest: dict[str, msgspec.Struct], box: FootprintBox, log_ns: int) -> SceneUpdate:
    """One vehicle's scene from the latest decoded inputs (`state`, `truth`, `trajectory`, `path`, `obstacles`)."""
    stamp = Time.from_ns(log_ns)
    entities = []
    state = latest.get("state")
    if state is not None:
        entities.append(_entity("footprint", stamp, cubes=[footprint_cube(box, state.x, state.y, state.psi)]))
    truth = latest.get("truth")
    if truth is not None:
        xs, ys = footprint_outline(box, truth.x, truth.y, truth.psi)
        entities.append(_entity("footprint_truth", stamp, lines=[_line(_LINE_LOOP, xs, ys, 0.04, _TRUTH, 0.02)]))
    trajectory = latest.get("trajectory")
    if trajectory is not None:
        entities.append(
            _entity("trajectory", stamp, lines=[_line(_LINE_STRIP, trajectory.x, trajectory.y, 0.08, _TRAJECTORY)])
        )
    path = latest.get("path")
    if path is not None:
        entities.append(_entity("global_path", stamp, lines=[_line(_LINE_STRIP, path.x, path.y, 0.05, _PATH, 0.01)]))
    obstacles = latest.get("obstacles")
    if obstacles is not None:
        cylinders = [
            CylinderPrimitive(
                pose=Pose(Vector3(o.x, o.y, 0.5), IDENTITY), size=Vector3(2 * o.radius_m, 2 * o.radius_m, 1.0),
                bottom_scale=1.0, top_scale=1.0, color=_OBSTACLE,
            )
            for o in obstacles.obstacles
        ]
        entities.append(_entity("obstacles", stamp, cylinders=cylinders))
    return SceneUpdate(deletions=[], entities=entities)


def sdf_grid(tile: SdfTile, log_ns: int) -> Grid | None:
    """The tile as a foxglove.Grid: rows flipped to south-first, pose at the south-west corner."""
    if tile.dtype != "float32" or len(tile.data) != tile.rows * tile.cols * 4:
        return None
    cells = np.frombuffer(tile.data, dtype="<f4").reshape(tile.rows, tile.cols)
    half_w, half_h = tile.cols * tile.resolution_m / 2, tile.rows * tile.resolution_m / 2
    return Grid(
        timestamp=Time.from_ns(log_ns),
        frame_id=FRAME_ID,
        pose=Pose(Vector3(tile.center_x - half_w, tile.center_y - half_h, 0.0), IDENTITY),
        column_count=tile.cols,
        cell_size=Vector2(tile.resolution_m, tile.resolution_m),
        row_stride=tile.cols * 4,
        cell_stride=4,
        fields=[PackedElementField(name="cost", offset=0, type=_NUMERIC_FLOAT32)],
        data=cells[::-1].tobytes(),
    )
