"""The global-planning scenarios, driven closed-loop: each completes, collision-free, its pose within its criteria.

One lockstep run per scenario (benchmarks/closed_loop.py, seed 0, the suite's
first seed), judged by the scenario's own `[criteria]` (benchmarks/suite.py
`failures`: outcome, no collision, no false completion, the final position and
heading limits, which follow the context's stopping margin), plus what the run
is there for. Apart from the run, what each strategy's first plan must be: the
bay plan ends in a reverse segment into the bay, the dead end is left by a
plan with a reverse leg, the coverage plan covers the field inside its
headland with reversing headland turns, the multi-stop routes keep the
one-way aisles. The worlds are in scenarios/README.md and each file's
`description`.

A run that does not yet complete is a strict xfail naming what the stack does
wrong there (KNOWN_FAILURES): it fails the suite the day it passes, so the mark
is removed with the fix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.closed_loop import run
from benchmarks.metrics import measure
from benchmarks.suite import failures
from common.scenario import load_scenario

SEED = 0
# The rows must paint this share of the field inside the headland (the headland itself is turning ground).
INSIDE_HEADLAND_COVERED = 0.95
KNOWN_FAILURES: dict[str, str] = {}  # scenario -> why its run fails today (none now)


def known(name: str):
    reason = KNOWN_FAILURES.get(name)
    return pytest.param(name, marks=pytest.mark.xfail(strict=True, reason=reason)) if reason else name


@pytest.fixture(scope="module")
def runs():
    """name -> (scenario, trace, metrics), each run once and shared by the tests below."""
    out = {}

    def get(name):
        if name not in out:
            sc = load_scenario(name)
            trace = run(sc, "steerstack", seed=SEED)
            out[name] = (sc, trace, measure(trace, sc))
        return out[name]

    return get


def plans_by(trace, strategy: str):
    return [p for p in trace.paths.values() if p.strategy == strategy]


def segments(path) -> list[tuple[int, int, int]]:
    """(first index, last index, direction) of each run of one direction."""
    out, start = [], 0
    for i in range(1, len(path.x) + 1):
        if i == len(path.x) or path.segment_id[i] != path.segment_id[start]:
            out.append((start, i - 1, path.direction[start]))
            start = i
    return out


def completed_within_criteria(sc, m) -> None:
    assert sc.criteria is not None  # in the evaluation suite
    assert m.outcome == "completed", m.reason
    assert m.collisions == 0 and m.min_clearance_m > 0.0
    assert failures(m, sc.criteria) == []


# -- parking garage: reverse into a 2.4 x 5.0 m bay ---------------------------------------------------------
BAY = (14.0, 16.4, 6.5)  # x0, x1, the bay's front line y


def test_garage_plan_backs_into_the_bay(runs):
    sc, trace, _m = runs("eval_parking_garage")
    plan = plans_by(trace, "hybrid_astar")[0]
    first, last, direction = segments(plan)[-1]
    assert direction == -1 and plan.y[first] < BAY[2] < plan.y[last]  # the last segment backs in from the aisle
    assert (plan.x[last], plan.y[last], plan.psi[last]) == pytest.approx(tuple(sc.mission.goal()), abs=1e-6)


@pytest.mark.parametrize("name", [known("eval_parking_garage")])
def test_garage_run_parks_in_the_bay(runs, name):
    sc, trace, m = runs(name)
    completed_within_criteria(sc, m)
    assert BAY[0] < trace.x[-1] < BAY[1] and trace.y[-1] > BAY[2]


# -- dead-end aisle: turn round and leave -----------------------------------------------------------------
def test_dead_end_plan_turns_round_with_a_reverse_leg(runs):
    _sc, trace, _m = runs("eval_dead_end_turn")
    plan = plans_by(trace, "hybrid_astar")[0]
    segs = segments(plan)
    assert len(segs) >= 2 and segs[0][2] == -1  # backs out of the pick face first ...
    assert math.cos(plan.psi[0]) > 0.9  # ... where it stood facing the dead end ...
    assert plan.x[-1] < 0.0 and math.sin(plan.psi[-1]) > 0.99  # ... and ends in the cross aisle heading north


@pytest.mark.parametrize("name", [known("eval_dead_end_turn")])
def test_dead_end_run_leaves_the_aisle(runs, name):
    sc, trace, m = runs(name)
    completed_within_criteria(sc, m)
    assert trace.x[-1] < 0.0


# -- field coverage: rows and headland turns --------------------------------------------------------------
def depth_inside(ring: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """How far each point lies inside the convex field's boundary (negative: outside)."""
    area2 = np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1])
    depth = np.full(len(pts), np.inf)
    for a, b in zip(ring, np.roll(ring, -1, axis=0)):
        t = (b - a) / np.linalg.norm(b - a)
        depth = np.minimum(depth, (pts - a) @ (np.array([-t[1], t[0]]) * np.sign(area2)))
    return depth


def painted(pts: np.ndarray, xs, ys, psis, half_width: float) -> np.ndarray:
    """Cells within half a swath either side of the poses (each pose paints a short band across its heading)."""
    covered = np.zeros(len(pts), dtype=bool)
    for x, y, psi in zip(xs, ys, psis):
        rel = pts - (x, y)
        along = rel @ (math.cos(psi), math.sin(psi))
        across = rel @ (-math.sin(psi), math.cos(psi))
        covered |= (np.abs(along) <= 0.2) & (np.abs(across) <= half_width)
    return covered


def field_inside_headland(task) -> tuple[np.ndarray, np.ndarray]:
    """The field's ring and the centres of the 0.25 m cells inside its headland."""
    ring = np.asarray([w[:2] for w in task.waypoints[:-1]], dtype=float)
    (x0, y0), (x1, y1) = ring.min(axis=0), ring.max(axis=0)
    gx, gy = np.meshgrid(np.arange(x0, x1, 0.25), np.arange(y0, y1, 0.25))
    cells = np.column_stack([gx.ravel(), gy.ravel()])
    return ring, cells[depth_inside(ring, cells) >= task.headland_m]


def test_coverage_plan_covers_the_field_inside_the_headland(runs):
    sc, trace, _m = runs("eval_field_coverage")
    (task,) = sc.mission.tasks
    plan = plans_by(trace, "coverage")[0]
    ring, inside = field_inside_headland(task)
    assert len(inside) > 1000
    assert any(d == -1 for d in plan.direction)  # rows 6 m apart < 2 R: the headland turns reverse
    assert depth_inside(ring, np.column_stack([plan.x, plan.y])).min() > 0.0  # every turn in the field
    # The implement works on the straight rows, forward; the headland turns lift it.
    row = [(x, y, p) for x, y, p, k, d in zip(plan.x, plan.y, plan.psi, plan.kappa, plan.direction)
           if d == 1 and abs(k) < 1e-3]
    assert painted(inside, *zip(*row), task.implement_width_m / 2).mean() >= INSIDE_HEADLAND_COVERED


@pytest.mark.parametrize("name", [known("eval_field_coverage")])
def test_coverage_run_drives_the_rows(runs, name):
    sc, trace, m = runs(name)
    completed_within_criteria(sc, m)
    (task,) = sc.mission.tasks
    _ring, inside = field_inside_headland(task)
    # The true rear axle, going straight ahead, painted the ground the rows cover.
    psi = np.unwrap(np.asarray(trace.psi))
    straight = (np.asarray(trace.v) > 0.5) & (np.abs(np.gradient(psi)) < 1e-3)
    xs, ys = np.asarray(trace.x)[straight], np.asarray(trace.y)[straight]
    assert painted(inside, xs[::5], ys[::5], psi[straight][::5], task.implement_width_m / 2).mean() \
        >= INSIDE_HEADLAND_COVERED


# -- warehouse: stops over the lane graph -----------------------------------------------------------------
def test_warehouse_plans_keep_the_one_way_aisles(runs):
    _sc, trace, _m = runs("eval_warehouse_stops")
    plans = plans_by(trace, "route_graph")
    assert len(plans) == 3  # one route per stop
    # Aisle y = 8 is one-way east, y = 14 one-way west: no path drives either the wrong way.
    for p in plans:
        for i in range(1, len(p.x)):
            dx = p.x[i] - p.x[i - 1]
            if abs(p.y[i] - 8.0) < 0.05 and 4.0 < p.x[i] < 34.0:
                assert dx > 0.0
            if abs(p.y[i] - 14.0) < 0.05 and 4.0 < p.x[i] < 34.0:
                assert dx < 0.0
    assert max(plans[1].x) > 34.0  # from A (aisle y = 8) to B (aisle y = 14): round by the east cross aisle


@pytest.mark.parametrize("name", [known("eval_warehouse_stops")])
def test_warehouse_run_waits_at_each_stop(runs, name):
    sc, trace, m = runs(name)
    completed_within_criteria(sc, m)
    t, x, y, v = (np.asarray(a) for a in (trace.t_s, trace.x, trace.y, trace.v))
    waits = [task for task in sc.mission.tasks if task.kind == "wait"]
    stops = [task.waypoints[-1] for task in sc.mission.tasks if task.kind == "route"]
    for wait, stop in zip(waits, stops):  # each wait follows the stop before it
        standing = (np.hypot(x - stop[0], y - stop[1]) < 1.0) & (np.abs(v) < 0.02)
        assert standing.sum() * (t[1] - t[0]) >= wait.duration_s


# -- blocked corridor: replan round the pallets ---------------------------------------------------------
@pytest.mark.parametrize("name", [known("eval_blocked_corridor")])
def test_blocked_corridor_run_replans_round_the_pallets(runs, name):
    sc, trace, m = runs(name)
    first, *replans = list(trace.paths.values())
    assert first.strategy == "waypoints"  # the mission's route, into the pallets
    completed_within_criteria(sc, m)
    assert replans and replans[-1].strategy == "hybrid_astar"
    assert max(replans[-1].y) > 0.5  # through the gap at the north wall
