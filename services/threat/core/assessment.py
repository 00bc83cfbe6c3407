"""Threat assessment over the forward corridor: severity, danger, emergency (paper V-B, V-D).

For each obstacle reaching into the corridor (corridor.py), with gap g (m,
free travel from the leading edge) and closing speed c = |v| + u (m/s; u is
the obstacle's velocity component against the travel direction):

    severity_i = clip(max(1 - g / corridor_range_m, 1 - ttc / ttc_horizon_s), 0, 1),
    ttc = g / c when c > 0 (else no time term),

so severity grows as the obstacle gets closer and as it approaches faster;
s = max over corridor obstacles (0 when the corridor is clear).

danger: the nearest corridor obstacle is within danger_range_m.
emergency (raw): a dynamic corridor obstacle (static ones too when
static_emergency) with g <= v^2 / (2 a_hard) + |v| T_react + emergency_margin_m.
The published flag rises with the raw flag and drops only after the raw flag
has been clear for release_clear_s (EmergencyLatch).

Dynamic obstacles are tested at their perceived position and where their
velocity puts them every PREDICTION_STEP_S up to prediction_s; the nearest counts.
Static map obstacles (with params.static_threats) come from sampling the corridor on a half-cell grid
against the static raster; their gap is conservative by up to half a cell.
"""

from __future__ import annotations

import msgspec
import numpy as np

from common.schemas import Obstacle
from common.vehicle import VehicleProfile
from common.world import StaticMap
from services.threat.core import kernels
from services.threat.core.corridor import Corridor
from services.threat.core.params import ThreatParams

STATIC_ID = "static_map"


class Finding(msgspec.Struct, frozen=True):
    """One obstacle in the corridor (a Struct: several are built every cycle)."""

    obstacle_id: str
    gap_m: float
    closing_mps: float
    static: bool


def severity(gap_m: float, closing_mps: float, params: ThreatParams) -> float:
    by_distance = 1.0 - gap_m / params.corridor_range_m
    by_time = 1.0 - (gap_m / closing_mps) / params.ttc_horizon_s if closing_mps > 1e-6 else 0.0
    return min(max(by_distance, by_time, 0.0), 1.0)


def emergency_distance(speed_mps: float, vehicle: VehicleProfile, params: ThreatParams) -> float:
    """Stopping + reaction distance + margin: an obstacle nearer than this needs the e-brake."""
    v = abs(speed_mps)
    return v * v / (2.0 * vehicle.hard_decel_mps2) + v * params.reaction_time_s + params.emergency_margin_m


def dynamic_findings(corridor: Corridor, speed_mps: float, obstacles: list[Obstacle],
                     params: ThreatParams) -> list[Finding]:
    """The corridor obstacles among `obstacles` (non-finite ones skipped), in their order: one compiled pass
    over all of them (kernels.corridor_disks)."""
    if not obstacles:
        return []
    disks = np.array([(ob.x, ob.y, ob.vx, ob.vy, ob.radius_m) for ob in obstacles], dtype=np.float64)
    gaps, closing = np.empty(len(obstacles)), np.empty(len(obstacles))
    kernels.corridor_disks(disks, float(params.prediction_s), abs(float(speed_mps)), *corridor.arc(),
                           float(corridor.lead_m), float(corridor.half_width_m), float(corridor.outer_extra_m),
                           float(corridor.length_m), gaps, closing)
    return [Finding(obstacles[i].id, float(gaps[i]), float(closing[i]), static=False)
            for i in np.flatnonzero(~np.isnan(gaps)).tolist()]


def static_finding(corridor: Corridor, speed_mps: float, static: StaticMap) -> Finding | None:
    step = static.resolution_m / 2
    s, e = corridor.sample_grid(step)
    x, y = corridor.to_world(s, e)
    hit_rows = np.flatnonzero(static.occupied_at(x, y).any(axis=1))
    if hit_rows.size == 0:
        return None
    s_hit = float(s[hit_rows[0], 0])
    return Finding(STATIC_ID, max(s_hit - step - corridor.lead_m, 0.0), abs(speed_mps), static=True)


class EmergencyLatch(msgspec.Struct, frozen=True):
    """The published emergency flag with release hysteresis."""

    active: bool = False
    clear_since_ns: int | None = None  # when the raw flag last went clear while active

    def update(self, raw: bool, now_ns: int, release_clear_s: float) -> "EmergencyLatch":
        if raw:
            return EmergencyLatch(active=True)
        if not self.active:
            return self
        since = self.clear_since_ns if self.clear_since_ns is not None else now_ns
        if now_ns - since >= release_clear_s * 1e9:
            return EmergencyLatch()
        return EmergencyLatch(active=True, clear_since_ns=since)


class Assessment(msgspec.Struct, frozen=True):
    severity: float
    danger: bool
    forward_distance_m: float | None  # nearest corridor obstacle, None when clear
    emergency: bool  # latched
    emergency_raw: bool  # this evaluation alone
    obstacle_id: str  # the nearest corridor obstacle ("" when clear)
    reason: str  # why the emergency stands ("" when not)
    direction: int = 1  # the travel direction the corridor was laid in (+1 / -1)


def evaluate(findings: list[Finding], speed_mps: float, vehicle: VehicleProfile, params: ThreatParams,
             latch: EmergencyLatch, now_ns: int) -> tuple[Assessment, EmergencyLatch]:
    nearest = min(findings, key=lambda f: (f.gap_m, f.obstacle_id), default=None)
    s = max((severity(f.gap_m, f.closing_mps, params) for f in findings), default=0.0)
    limit = emergency_distance(speed_mps, vehicle, params)
    trigger = min(
        (f for f in findings if f.gap_m <= limit and (params.static_emergency or not f.static)),
        key=lambda f: (f.gap_m, f.obstacle_id), default=None,
    )
    raw = trigger is not None
    latch = latch.update(raw, now_ns, params.release_clear_s)
    if trigger is not None:
        reason = f"obstacle {trigger.obstacle_id} at {trigger.gap_m:.2f} m <= {limit:.2f} m"
    elif latch.active:
        reason = "holding: corridor clear for less than release time"
    else:
        reason = ""
    return (
        Assessment(
            severity=s,
            danger=nearest is not None and nearest.gap_m <= params.danger_range_m,
            forward_distance_m=None if nearest is None else nearest.gap_m,
            emergency=latch.active,
            emergency_raw=raw,
            obstacle_id="" if nearest is None else nearest.obstacle_id,
            reason=reason,
        ),
        latch,
    )
