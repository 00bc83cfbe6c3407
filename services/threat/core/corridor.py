"""The forward corridor: the vehicle's swept path ahead at its current curvature.

The rear axle follows a circle of curvature kappa = tan(delta) / wheelbase
(a straight line when |kappa| < 1e-4), forwards when v > 0 and backwards when
v < 0. Corridor coordinates of a point:

- s: arc length the rear axle travels (in the travel direction) until it is
  abreast of the point (negative behind);
- e: lateral offset from that arc, positive towards the turn centre (left of
  the vehicle when straight).

The corridor is s in [lead, lead + length] (lead = rear axle to the leading
edge: the front bumper forwards, the rear bumper in reverse) and
e in [-(half_width + outer_extra), half_width]; half_width = vehicle width / 2
+ margin; outer_extra is the off-tracking of the outer corners on an arc
(the swept annulus of a rectangle about the turn centre). On an arc the
length is capped below half a turn so that s stays unambiguous.

The (s, e) mapping and the disk test run compiled (kernels.py,
`corridor_coords`, `corridor_disks`): a disk reaches into the corridor when
s +- radius overlaps [lead, lead + length] and e +- radius overlaps the
e range; its gap is max(s - radius - lead, 0), the free travel from the
leading edge; the travel direction at s is psi (+ pi in reverse) + kappa
direction s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.vehicle import VehicleProfile
from services.threat.core import kernels

STRAIGHT_KAPPA = 1e-4  # 1/m; below this the arc is a line (radius > 10 km)


@dataclass(frozen=True)
class Corridor:
    x: float  # rear axle, ENU
    y: float
    psi: float
    kappa: float  # 1/m, signed (left positive)
    direction: int  # +1 forward, -1 reverse
    lead_m: float
    half_width_m: float
    outer_extra_m: float
    length_m: float

    @classmethod
    def ahead(cls, x: float, y: float, psi: float, delta: float, direction: int,
              vehicle: VehicleProfile, margin_m: float, range_m: float) -> "Corridor":
        kappa = math.tan(delta) / vehicle.wheelbase_m
        lead = vehicle.front_m if direction > 0 else vehicle.rear_overhang_m
        half_width = vehicle.width_m / 2 + margin_m
        outer_extra = 0.0
        length = range_m
        if abs(kappa) >= STRAIGHT_KAPPA:
            radius = 1.0 / abs(kappa)
            outer = radius + vehicle.width_m / 2
            outer_extra = math.hypot(outer, max(vehicle.front_m, vehicle.rear_overhang_m)) - outer
            length = max(min(range_m, 0.95 * math.pi * radius - lead), 0.0)
        return cls(x, y, psi, kappa, direction, lead, half_width, outer_extra, length)

    @property
    def straight(self) -> bool:
        return abs(self.kappa) < STRAIGHT_KAPPA

    def to_corridor(self, px, py) -> tuple[np.ndarray, np.ndarray]:
        """ENU points -> (s, e)."""
        px, py = np.broadcast_arrays(np.asarray(px, dtype=np.float64), np.asarray(py, dtype=np.float64))
        s, e = np.empty(px.shape), np.empty(px.shape)
        kernels.to_corridor_into(np.ascontiguousarray(px).reshape(-1), np.ascontiguousarray(py).reshape(-1),
                                 *self.arc(), s.reshape(-1), e.reshape(-1))
        return s, e

    def arc(self) -> tuple[float, float, float, float, int, bool]:
        """x, y, psi, kappa, direction, straight: the kernels' arguments for the rear axle's arc (typed as
        `kernels.warm_up` compiled them)."""
        return float(self.x), float(self.y), float(self.psi), float(self.kappa), int(self.direction), self.straight

    def to_world(self, s, e) -> tuple[np.ndarray, np.ndarray]:
        """(s, e) -> ENU points."""
        s = np.asarray(s, dtype=float)
        e = np.asarray(e, dtype=float)
        sigma = self.direction * s
        if self.straight:
            lx, ly = sigma, e
        else:
            k = self.kappa
            th = k * sigma
            side = math.copysign(1.0, k)
            lx = np.sin(th) / k - e * side * np.sin(th)
            ly = (1.0 - np.cos(th)) / k + e * side * np.cos(th)
        c, sn = math.cos(self.psi), math.sin(self.psi)
        return self.x + c * lx - sn * ly, self.y + sn * lx + c * ly

    def sample_grid(self, step_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(s, e) of a grid covering the corridor, s rows ascending, edges included."""
        n_s = max(int(math.ceil(self.length_m / step_m)), 0) + 1
        s = self.lead_m + np.linspace(0.0, n_s - 1, n_s) * step_m
        lo, hi = -(self.half_width_m + self.outer_extra_m), self.half_width_m
        n_e = max(int(math.ceil((hi - lo) / step_m)), 1) + 1
        e = np.linspace(lo, hi, n_e)
        return np.broadcast_to(s[:, None], (n_s, n_e)), np.broadcast_to(e[None, :], (n_s, n_e))
