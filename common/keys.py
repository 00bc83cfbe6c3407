"""The only place Zenoh key expressions are built.

Layout (docs/design.md, "Key layout"): `fleet/{vehicle}/{service}/{topic}` for data,
`fleet/{vehicle}/alive/{service}` for liveliness tokens. Queryables use the
same layout (`.../global_planner/plan`, `.../mission_manager/command`).
"""

from __future__ import annotations

import re
from typing import NamedTuple

ROOT = "fleet"
_ID = re.compile(r"^[A-Za-z0-9_\-]+$")


def check_id(name: str, what: str = "vehicle id") -> str:
    """A key chunk must not contain '/', '*', '$', '#', '?' or be empty."""
    if not _ID.match(name):
        raise ValueError(f"{what} {name!r} must match [A-Za-z0-9_-]+")
    return name


def key(vehicle: str, service: str, topic: str) -> str:
    return f"{ROOT}/{check_id(vehicle)}/{service}/{topic}"


def alive(vehicle: str, service: str) -> str:
    return f"{ROOT}/{check_id(vehicle)}/alive/{service}"


def alive_any(vehicle: str = "*") -> str:
    return f"{ROOT}/{vehicle}/alive/*"


ALL = f"{ROOT}/**"


class Topic(NamedTuple):
    service: str
    topic: str
    schema: str  # name in common.schemas.MESSAGE_TYPES
    publisher: str
    rate: str
    kind: str = "pub"  # "pub" | "query"

    def for_vehicle(self, vehicle: str) -> str:
        return key(vehicle, self.service, self.topic)

    def for_every_vehicle(self) -> str:
        """`fleet/*/{service}/{topic}`: one subscriber for every vehicle a fleet-mode process serves."""
        return f"{ROOT}/*/{self.service}/{self.topic}"


STATE = Topic("localization", "state", "VehicleState", "vehicle_sim", "50 Hz")
OBSTACLES = Topic("perception", "obstacles", "PerceivedObstacles", "vehicle_sim", "10 Hz")
GROUND_TRUTH = Topic("vehicle_sim", "ground_truth", "GroundTruth", "vehicle_sim", "50 Hz")
PATH = Topic("global_planner", "path", "GlobalPath", "global_planner", "on change")
PLAN = Topic("global_planner", "plan", "PlanRequest -> PlanReply", "global_planner", "on request", "query")
SDF = Topic("threat", "sdf", "SdfTile", "threat", "10 Hz")
THREAT = Topic("threat", "assessment", "ThreatAssessment", "threat", "10 Hz")
EBRAKE = Topic("threat", "ebrake", "EmergencyBrake", "threat", "on change; 10 Hz while set")
THREAT_CONFIG = Topic("threat", "config", "ThreatConfig", "threat", "at start; 1 Hz")
PLANNER_COMMAND = Topic(
    "mission_manager", "planner_command", "PlannerCommand", "mission_manager", "on change; 2 Hz"
)
MISSION_STATE = Topic("mission_manager", "state", "MissionState", "mission_manager", "on change; 2 Hz")
MISSION_COMMAND = Topic(
    "mission_manager", "command", "MissionRequest -> MissionReply", "mission_manager", "on request", "query"
)
TRAJECTORY = Topic("local_planner", "trajectory", "Trajectory", "local_planner", "10 Hz; at once on e-brake")
PLANNER_STATUS = Topic("local_planner", "status", "PlannerStatus", "local_planner", "10 Hz")
PLANNER_CONFIG = Topic("local_planner", "config", "PlannerConfig", "local_planner", "at start; 1 Hz")

TOPICS: tuple[Topic, ...] = (
    STATE,
    OBSTACLES,
    GROUND_TRUTH,
    PATH,
    PLAN,
    SDF,
    THREAT,
    EBRAKE,
    THREAT_CONFIG,
    PLANNER_COMMAND,
    MISSION_STATE,
    MISSION_COMMAND,
    TRAJECTORY,
    PLANNER_STATUS,
    PLANNER_CONFIG,
)


def parse(key_expr: str) -> tuple[str, str, str] | None:
    """`fleet/amr1/threat/sdf` -> ("amr1", "threat", "sdf"); None if not ours."""
    parts = str(key_expr).split("/")
    if len(parts) != 4 or parts[0] != ROOT:
        return None
    return parts[1], parts[2], parts[3]


def topic_of(key_expr: str) -> Topic | None:
    parsed = parse(key_expr)
    if parsed is None:
        return None
    _, service, topic = parsed
    for t in TOPICS:
        if t.service == service and t.topic == topic:
            return t
    return None
