"""Threat parameters: the tile geometry, the static map and the assessment tunables.

Every field has its unit in the name and its limits in `Meta`; a bad value in a
params TOML fails at start naming the field (common.config).
"""

from __future__ import annotations

from typing import Annotated, Any

import msgspec
from msgspec import Meta


class TileSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The SDF tile: ThreatParams.tile, else (in simulation) the scenario's sdf_size_cells, sdf_resolution_m,
    inflation_m."""

    rows: Annotated[int, Meta(ge=16, le=1024)] = 200
    cols: Annotated[int, Meta(ge=16, le=1024)] = 200
    resolution_m: Annotated[float, Meta(ge=0.02, le=1.0)] = 0.2
    inflation_m: Annotated[float, Meta(ge=0.0, le=10.0)] = 0.5

    @classmethod
    def from_scenario(cls, scenario) -> "TileSpec":
        n = scenario.sdf_size_cells
        return cls(rows=n, cols=n, resolution_m=scenario.sdf_resolution_m, inflation_m=scenario.inflation_m)


class ThreatParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Forward-corridor assessment (see README for the formulas)."""

    # Corridor half-width = vehicle width / 2 + this, each side.
    corridor_margin_m: Annotated[float, Meta(ge=0.0, le=5.0)] = 0.3
    # How far beyond the leading edge the corridor reaches.
    corridor_range_m: Annotated[float, Meta(gt=0.0, le=200.0)] = 15.0
    # A corridor obstacle this close (from the leading edge) sets `danger`.
    danger_range_m: Annotated[float, Meta(gt=0.0, le=200.0)] = 8.0
    # T_react (paper V-B): cycle + latency + actuator delay.
    reaction_time_s: Annotated[float, Meta(ge=0.0, le=5.0)] = 0.5
    # Added to stopping + reaction distance for the emergency test.
    emergency_margin_m: Annotated[float, Meta(ge=0.0, le=10.0)] = 0.5
    # The emergency flag drops only after the corridor was clear this long.
    release_clear_s: Annotated[float, Meta(ge=0.0, le=60.0)] = 1.0
    # Severity reaches 1 at time-to-contact 0 and 0 at this horizon.
    ttc_horizon_s: Annotated[float, Meta(gt=0.0, le=60.0)] = 4.0
    # Dynamic obstacles are also tested where they will be (constant velocity) every 0.25 s up to this long.
    prediction_s: Annotated[float, Meta(ge=0.0, le=5.0)] = 1.5
    # Static map obstacles raise `danger` and severity too. Off by default: the planner's
    # full-footprint SDF sweep already gates every candidate on them, and the paper's
    # obstacle threats are the perceived ones (section I, inputs table); a straight
    # corridor against a slalom's shelf ends stopped the AMR in front of every turn.
    static_threats: bool = False
    # With static_threats: static map obstacles raise the emergency too.
    static_emergency: bool = False
    # Below this |v| the travel direction is the last one seen (v = 0 has no sign).
    stationary_speed_mps: Annotated[float, Meta(ge=0.0, le=1.0)] = 0.05
    # Shell: a state older than this (by receipt) gets no SDF tile that cycle.
    max_state_age_s: Annotated[float, Meta(gt=0.0, le=5.0)] = 0.2
    # Shell: assessment / SDF loop rate.
    rate_hz: Annotated[float, Meta(gt=0.0, le=100.0)] = 10.0
    # The SDF tile ([tile]); absent: the scenario's (simulation). A real vehicle sets it.
    tile: TileSpec | None = None
    # The static map: a TOML file with a [world] table (scenarios/README.md format), relative paths from the
    # working directory; "": the scenario's world (simulation).
    map: str = ""
    # The threat implementation's own parameters ([model] table), checked by the implementation at build
    # (services/threat/registry.py): the baseline takes none.
    model: dict[str, Any] = {}

    def __post_init__(self) -> None:
        if self.static_emergency and not self.static_threats:
            raise ValueError("static_emergency=true needs static_threats=true")
        if self.danger_range_m > self.corridor_range_m:
            raise ValueError(
                f"danger_range_m={self.danger_range_m} must be <= corridor_range_m={self.corridor_range_m}"
            )
