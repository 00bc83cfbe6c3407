"""The fleet's reservation table (services/mission_manager/core/reservations.py) on hand-made meetings.

Carts follow polyline routes under the table's decisions (accelerating while granted, braking at once when
refused), the table hearing their poses every 0.1 s tick: a head-on meeting in one aisle, a crossing, three
routes crossing each other in a triangle. Each ends with every cart at its goal (no deadlock), no cell ever
held by two, no contact, and the same run twice gives the same decisions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.vehicle import load_vehicle
from services.mission_manager.core.reservations import Footprint, ReservationTable
from services.vehicle_sim import collision
from services.vehicle_sim.fleet import vehicle_gap

DT = 0.1
AMR = load_vehicle("warehouse_amr")


def polyline(points, step=0.1):
    xs, ys, ps = [], [], []
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        n = max(1, round(math.hypot(x1 - x0, y1 - y0) / step))
        for i in range(n):
            xs.append(x0 + (x1 - x0) * i / n)
            ys.append(y0 + (y1 - y0) * i / n)
            ps.append(math.atan2(y1 - y0, x1 - x0))
    xs.append(points[-1][0])
    ys.append(points[-1][1])
    ps.append(ps[-1])
    return np.array(xs), np.array(ys), np.array(ps)


class Cart:
    def __init__(self, points):
        self.x, self.y, self.psi = polyline(points)
        self.arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(self.x), np.diff(self.y)))])
        self.s = self.v = 0.0

    def pose(self):
        return (float(np.interp(self.s, self.arc, self.x)), float(np.interp(self.s, self.arc, self.y)),
                float(self.psi[min(np.searchsorted(self.arc, self.s), len(self.psi) - 1)]))

    def drive(self, granted: bool):
        if granted:
            self.v = min(AMR.max_speed_mps, self.v + AMR.max_accel_mps2 * DT)
        else:
            self.v = max(0.0, self.v - AMR.hard_decel_mps2 * DT)
        self.s = min(self.s + self.v * DT, self.arc[-1])

    @property
    def done(self):
        return self.s >= self.arc[-1]


def simulate(routes: dict[str, list], ticks: int = 2000):
    table = ReservationTable({v: Footprint.of(AMR) for v in routes})
    carts = {v: Cart(points) for v, points in routes.items()}
    for v, c in carts.items():
        table.set_route(v, f"{v}-r1", c.x, c.y, c.psi)
    log, min_gap = [], math.inf
    corners = np.asarray(AMR.footprint_corners())
    for _ in range(ticks):
        for v, c in carts.items():
            table.update(v, *c.pose(), c.v)
        decisions = table.decide()
        log.append(tuple(d.granted for d in decisions))
        held = {v: table.holds(v) for v in carts}
        names = sorted(held)
        for i, a in enumerate(names):
            for b in names[i + 1:]:
                assert held[a].isdisjoint(held[b]), f"{a} and {b} hold a cell together"
        for d in decisions:
            carts[d.vehicle].drive(d.granted)
        fps = [collision.place_footprint(corners, *c.pose()) for c in carts.values()]
        min_gap = min([min_gap] + [vehicle_gap(a, b) for i, a in enumerate(fps) for b in fps[i + 1:]])
        if all(c.done for c in carts.values()):
            break
    return carts, log, min_gap


def waits(log, index):
    return sum(not granted[index] for granted in log)


# A head-on meeting: a drives east along y = 0 and turns north at x = 20; b comes north up x = 20 and turns
# west along the same aisle, then north at x = 4. Whoever asks first takes the aisle; the other waits short.
HEAD_ON = {"a": [(0.0, 0.0), (20.0, 0.0), (20.0, 12.0)], "b": [(20.0, -12.0), (20.0, 0.0), (4.0, 0.0), (4.0, 12.0)]}
CROSSING = {"a": [(0.0, 0.0), (20.0, 0.0)], "b": [(10.0, -10.0), (10.0, 10.0)]}  # both reach (10, 0) together
# Three routes crossing each other in a small triangle, (0, 0), (4, 0), (4, -3.2): where a cycle of waits could
# close if a vehicle stopped inside a crossing.
THREE_WAY = {"a": [(-10.0, 0.0), (14.0, 0.0)], "b": [(4.0, -12.0), (4.0, 10.0)], "c": [(10.0, -8.0), (-10.0, 8.0)]}


@pytest.mark.parametrize("routes", [HEAD_ON, CROSSING, THREE_WAY], ids=["head_on", "crossing", "three_way"])
def test_every_meeting_resolves_without_contact_or_deadlock(routes):
    carts, log, min_gap = simulate(routes)
    assert all(c.done for c in carts.values()), "a cart never reached its goal: deadlock"
    assert min_gap > 0.5  # two held regions keep 2 x margin_m apart, less the cells' rounding
    assert any(not all(granted) for granted in log), "nobody ever had to wait: not a meeting"
    assert simulate(routes)[1] == log  # deterministic


def test_the_lower_id_wins_a_crossing_reached_on_the_same_tick():
    _, log, _ = simulate(CROSSING)
    assert waits(log, 0) == 0 and waits(log, 1) > 0


def test_the_first_to_reserve_the_aisle_keeps_it_whatever_its_id():
    # b starts closer to the shared aisle than a: it reserves it first and a waits, though a's id is lower.
    routes = {"a": [(-8.0, 0.0), (20.0, 0.0), (20.0, 12.0)], "b": [(20.0, -2.5), (20.0, 0.0), (4.0, 0.0), (4.0, 12.0)]}
    carts, log, _ = simulate(routes)
    assert all(c.done for c in carts.values())
    assert waits(log, 1) == 0 and waits(log, 0) > 0


def test_a_vehicle_still_planning_holds_back_every_extension():
    table = ReservationTable({v: Footprint.of(AMR) for v in ("a", "b")})
    x, y, psi = polyline(CROSSING["a"])
    table.set_route("a", "a-r1", x, y, psi)
    table.update("a", 0.0, 0.0, 0.0, 0.0)
    table.update("b", 10.0, -10.0, math.pi / 2, 0.0)
    assert table.decide(planning=["b"])[0] == ("a", False, "b is planning its route", "b")
    assert table.decide()[0].granted  # b's route known (here: none): a goes


def test_without_a_route_a_vehicle_holds_only_where_it_stands():
    table = ReservationTable({"a": Footprint.of(AMR)})
    table.update("a", 5.0, 5.0, 0.0, 0.0)
    assert table.decide() == [("a", True, "", "")]
    cells = table.holds("a")
    assert len(cells) == 5 * 4  # x 4.45..6.05, y 4.3..5.7: the 0.8 x 0.6 m footprint inflated by 0.4 m, 0.5 m cells
