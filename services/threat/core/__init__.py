"""Threat core (pure, no Zenoh): SDF tile + forward-corridor threat assessment."""

from services.threat.core.assessment import Assessment, EmergencyLatch, Finding, emergency_distance, severity
from services.threat.core.corridor import Corridor
from services.threat.core.params import ThreatParams, TileSpec
from services.threat.core.threat import ThreatCore, ThreatState
from services.threat.core.tile import build_tile, cell_centre, cell_of, inflation_cost, stamp_disk

__all__ = [
    "Assessment",
    "Corridor",
    "EmergencyLatch",
    "Finding",
    "ThreatCore",
    "ThreatParams",
    "ThreatState",
    "TileSpec",
    "build_tile",
    "cell_centre",
    "cell_of",
    "emergency_distance",
    "inflation_cost",
    "severity",
    "stamp_disk",
]
