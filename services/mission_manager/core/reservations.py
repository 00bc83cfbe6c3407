"""Right of way in a fleet: a central, deterministic reservation table of route cells.

One mission manager process serves the whole fleet, so one table decides for
every vehicle, in the order of their ids, on every tick (README, "Right of
way"). The world is cut into square cells; a vehicle's route is the cells its
footprint, inflated by `margin_m`, sweeps along its global path (sampled every
`sample_m`), and each sample knows its cells.

A vehicle *holds* the cells under its footprint now and those of the samples it
was granted, from where it is (`k_now`) to its grant's end (`k_end`); no two
vehicles ever hold a cell together. Each tick a vehicle whose stop distance
(v * reaction_s + v^2 / 2 hard_decel + stop_margin_m) reaches past its grant
asks for more: the samples up to that point and on until a *safe run*, a
stretch of `safe_run_m` (its stop distance at full speed) whose footprints
touch no other vehicle's remaining route nor what it holds. The request is
taken whole or not at all: granted when no other vehicle holds any of its
cells, refused (the vehicle yields, told to hold) otherwise.

Why this does not deadlock: a grant always ends in a safe run, and a vehicle is
refused only once its stop distance reaches its grant's end, so it comes to
rest inside that safe run, off every other vehicle's remaining route. A waiting
vehicle therefore holds no cell another's route needs; a moving one frees its
cells as it drives. A head-on meeting in one aisle and a crossing resolve the
same way: the aisle or the crossing is part of one request, taken by the first
to ask (the lower id on the same tick), and the other waits short of it.
Extensions wait while a vehicle of the fleet is still planning (its route is
not known yet). Limits: a route planned later (a replan, the next task) may run
through a vehicle already waiting there, and a vehicle parked at its goal on
another's route blocks it for good; the mission's yield timeout ends that wait.
"""

from __future__ import annotations

import math
from typing import Annotated, NamedTuple, Sequence

import msgspec
import numpy as np
from msgspec import Meta

_BIAS = 1 << 20  # cell indices are packed into one int: (ix + _BIAS) << 21 | (iy + _BIAS)


class ReservationParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The reservation table's geometry and stop distances (the mission manager's `[reservations]` table)."""

    cell_m: Annotated[float, Meta(ge=0.1, le=5.0)] = 0.5
    margin_m: Annotated[float, Meta(ge=0.0, le=5.0)] = 0.4  # footprint inflation: two held regions keep 2x apart
    sample_m: Annotated[float, Meta(ge=0.05, le=2.0)] = 0.25  # route resampling step
    reaction_s: Annotated[float, Meta(ge=0.0, le=5.0)] = 0.6  # from a refusal to the brake (tick, command, cycle)
    stop_margin_m: Annotated[float, Meta(ge=0.0, le=20.0)] = 1.0


class Footprint(NamedTuple):
    """What the table needs of a vehicle's profile."""

    length_m: float
    width_m: float
    rear_overhang_m: float
    max_speed_mps: float
    hard_decel_mps2: float

    @classmethod
    def of(cls, profile) -> Footprint:
        return cls(profile.length_m, profile.width_m, profile.rear_overhang_m, profile.max_speed_mps,
                   profile.hard_decel_mps2)

    def stop_distance_m(self, v: float, params: ReservationParams) -> float:
        v = abs(v)
        return v * params.reaction_s + v * v / (2.0 * self.hard_decel_mps2) + params.stop_margin_m


class Decision(NamedTuple):
    vehicle: str
    granted: bool
    reason: str = ""  # why refused: who holds what it needs, or whose route is not known yet
    holder: str = ""


class _Route(NamedTuple):
    route_id: str
    s: np.ndarray  # arc length of each sample
    x: np.ndarray
    y: np.ndarray
    cells: list[frozenset[int]]  # per sample
    last: dict[int, int]  # cell -> last sample that covers it


class _Vehicle:
    def __init__(self, footprint: Footprint, params: ReservationParams) -> None:
        self.footprint = footprint
        self.stencil = _stencil(footprint, params)
        self.route: _Route | None = None
        self.k_now = 0
        self.k_end = 0
        self.v = 0.0
        self.occupancy: frozenset[int] = frozenset()

    def held(self) -> set[int]:
        cells = set(self.occupancy)
        if self.route is not None:
            for k in range(self.k_now, self.k_end + 1):
                cells |= self.route.cells[k]
        return cells

    def on_route(self, cell: int) -> bool:
        """The cell lies on what is left of this vehicle's route."""
        return self.route is not None and self.route.last.get(cell, -1) >= self.k_now


def _stencil(fp: Footprint, params: ReservationParams) -> np.ndarray:
    """Points (P, 2) in the rear-axle frame, no further apart than half a cell, filling the inflated rectangle."""
    m, step = params.margin_m, params.cell_m / 2.0
    xs = np.linspace(-fp.rear_overhang_m - m, fp.length_m - fp.rear_overhang_m + m,
                     max(2, math.ceil((fp.length_m + 2 * m) / step) + 1))
    ys = np.linspace(-fp.width_m / 2 - m, fp.width_m / 2 + m, max(2, math.ceil((fp.width_m + 2 * m) / step) + 1))
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def _cells(stencil: np.ndarray, x: float, y: float, psi: float, cell_m: float) -> frozenset[int]:
    c, s = math.cos(psi), math.sin(psi)
    wx = x + stencil[:, 0] * c - stencil[:, 1] * s
    wy = y + stencil[:, 0] * s + stencil[:, 1] * c
    ix = np.floor(wx / cell_m).astype(np.int64) + _BIAS
    iy = np.floor(wy / cell_m).astype(np.int64) + _BIAS
    return frozenset(np.unique((ix << 21) | iy).tolist())


class ReservationTable:
    """Every vehicle's route cells, position and grant; `decide` is the one place right of way is given."""

    def __init__(self, footprints: dict[str, Footprint], params: ReservationParams = ReservationParams()) -> None:
        self.params = params
        self.vehicles = {v: _Vehicle(fp, params) for v, fp in sorted(footprints.items())}

    def set_route(self, vehicle: str, route_id: str, x: Sequence[float], y: Sequence[float],
                  psi: Sequence[float]) -> None:
        """A new route (its dense path): the grant starts again where the vehicle stands."""
        veh, p = self.vehicles[vehicle], self.params
        x, y, psi = (np.asarray(a, dtype=float) for a in (x, y, psi))
        seg = np.hypot(np.diff(x), np.diff(y))
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        keep = [0]
        for k in range(1, len(arc)):  # resample: one sample every sample_m, and the end
            if arc[k] - arc[keep[-1]] >= p.sample_m or k == len(arc) - 1:
                keep.append(k)
        idx = np.asarray(keep)
        cells = [_cells(veh.stencil, x[k], y[k], psi[k], p.cell_m) for k in idx]
        last: dict[int, int] = {}
        for k, cs in enumerate(cells):
            for c in cs:
                last[c] = k
        veh.route = _Route(route_id, arc[idx], x[idx], y[idx], cells, last)
        veh.k_now = veh.k_end = 0

    def clear_route(self, vehicle: str) -> None:
        """No route (planning, ended): the vehicle holds only where it stands."""
        veh = self.vehicles[vehicle]
        veh.route, veh.k_now, veh.k_end = None, 0, 0

    def route_id(self, vehicle: str) -> str:
        route = self.vehicles[vehicle].route
        return route.route_id if route is not None else ""

    def update(self, vehicle: str, x: float, y: float, psi: float, v: float) -> None:
        """Where the vehicle is now (its localization): its footprint's cells and its place on the route."""
        veh, p = self.vehicles[vehicle], self.params
        veh.v = v
        veh.occupancy = _cells(veh.stencil, x, y, psi, p.cell_m)
        route = veh.route
        if route is None:
            return
        ahead = np.searchsorted(route.s, route.s[veh.k_now] + 3.0, side="right")  # monotone: never backwards
        window = slice(veh.k_now, max(ahead, veh.k_now + 1))
        d = np.hypot(route.x[window] - x, route.y[window] - y)
        veh.k_now = veh.k_now + int(np.argmin(d))
        veh.k_end = max(veh.k_end, veh.k_now)

    def decide(self, planning: Sequence[str] = ()) -> list[Decision]:
        """Each vehicle's right of way now, in id order (a lower id wins a tie on the same tick)."""
        return [self._decide(v, planning) for v in self.vehicles]

    def _decide(self, vehicle: str, planning: Sequence[str]) -> Decision:
        veh, p = self.vehicles[vehicle], self.params
        route = veh.route
        if route is None:
            return Decision(vehicle, True)
        last = len(route.s) - 1
        reach = route.s[veh.k_now] + veh.footprint.stop_distance_m(veh.v, p)
        target = min(int(np.searchsorted(route.s, reach)), last)
        if veh.k_end >= target:
            return Decision(vehicle, True)
        waiting = sorted(v for v in planning if v != vehicle)
        if waiting:
            return Decision(vehicle, False, f"{waiting[0]} is planning its route", waiting[0])
        others = [(u, o, o.held()) for u, o in self.vehicles.items() if u != vehicle]

        def safe(k: int) -> bool:
            return not any(o.on_route(c) or c in held for c in route.cells[k] for _, o, held in others)

        safe_run_m = veh.footprint.stop_distance_m(veh.footprint.max_speed_mps, p)
        run_start = veh.k_end if safe(veh.k_end) else None
        k = veh.k_end
        while k < last:
            k += 1
            if not safe(k):
                run_start = None
            elif run_start is None:
                run_start = k
            if k >= target and run_start is not None and route.s[k] - route.s[run_start] >= safe_run_m:
                break
        request: set[int] = set()
        for j in range(veh.k_end + 1, k + 1):
            request |= route.cells[j]
        for u, _, held in others:
            if not request.isdisjoint(held):
                return Decision(vehicle, False, f"{u} holds the way ahead", u)
        veh.k_end = k
        return Decision(vehicle, True)

    def holds(self, vehicle: str) -> set[int]:
        """The cells the vehicle holds now (tests, pictures)."""
        return self.vehicles[vehicle].held()
