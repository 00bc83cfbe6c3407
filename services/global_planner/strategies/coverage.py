"""The `coverage` strategy: boustrophedon rows over a convex field, joined by headland turns.

The request's waypoints are the field's boundary ring, closed (the last point
repeats the first), with `implement_width_m` (the swath) and `headland_m`
(the strip inside the boundary kept for turning; default: what the turn needs,
the turning radius + the vehicle's front + half its width).

- Rows run parallel to the field's longest edge, one swath apart, across the
  field shrunk by the headland (convex polygon inset by half-plane clipping);
  the first and last rows sit half a swath inside it (so the last spacing may
  be narrower).
- Headland turns join a row's end pose to the next row's start pose with the
  shortest Reeds-Shepp word (reeds_shepp.py) that keeps the footprint inside
  the field: with row spacing >= 2R (R: min turning radius x
  search_turn_radius_margin, else x search_turn_radius_fallback_margin when a
  turn does not fit at it) that is a forward loop turn (arc, straight,
  arc); below 2R a fishtail with a reverse segment (C|C|C), or a forward bulb
  (C S C turning away first) when the vehicle cannot reverse.
- Run-in and run-out: a turn ends `row_run_in_m` (halved, then none, when
  that does not fit) before the next row on its line, and the last row runs
  out as far into the headland. At 1.05 R_min and no run-in the tractor of
  eval_field_coverage reached each row after a fishtail 0.13-0.17 rad off its
  heading and still turning (0.1 rad/s), so the first 1.6-2.6 m of the rows
  were not driven straight, and it braked to its final stop on the last row.
- The route starts at whichever end of the first or last row is nearest the
  vehicle, reached by a clear Reeds-Shepp word from the start pose when there
  is one (else the path starts at the row, with a warning).

Stats: covered_fraction (field cells under a swath / field cells, on a raster
of a tenth of a swath: the headland is outside the rows, so it counts as
uncovered), path_length_m, rows. A non-convex or open polygon, a headland
that leaves no field, or a turn that does not fit is refused naming it.
"""

from __future__ import annotations

import math

import numpy as np

from common.world import points_in_polygon
from services.global_planner.footprint import footprint_clearance, outline_samples
from services.global_planner.strategies import reeds_shepp
from services.global_planner.strategies.base import DensePath, PlanError, StrategyInput
from services.global_planner.strategies.pieces import Piece, densify, sample_poses, total_length
from services.global_planner.validate import validation_resolution

NAME = "coverage"
SEES_WORLD = True
_CLOSE_M = 1e-6


def setup(world, vehicle, params):
    """The raster the turns are checked on (validate.py's), built once per world."""
    return world.raster(validation_resolution(vehicle))


def field_polygon(inp: StrategyInput) -> np.ndarray:
    """The field's vertices (n, 2), counter-clockwise, checked: closed, simple, convex."""
    pts = [(w.x, w.y) for w in inp.waypoints]
    gap = math.dist(pts[0], pts[-1])
    if gap > _CLOSE_M:
        raise PlanError(f"the field polygon does not close: the last point ({pts[-1][0]:.2f}, {pts[-1][1]:.2f}) is "
                        f"{gap:.2f} m from the first ({pts[0][0]:.2f}, {pts[0][1]:.2f}); repeat the first point last")
    if len(pts) < 4:
        raise PlanError(f"the field polygon needs at least 3 corners and the first repeated to close it, "
                        f"got {len(pts)} points")
    ring = np.array(pts[:-1], dtype=float)
    keep = np.hypot(*(ring - np.roll(ring, -1, axis=0)).T) > _CLOSE_M
    ring = ring[keep]
    if len(ring) < 3:
        raise PlanError("the field polygon has fewer than 3 distinct corners")
    area = 0.5 * float(np.sum(ring[:, 0] * np.roll(ring[:, 1], -1) - np.roll(ring[:, 0], -1) * ring[:, 1]))
    if abs(area) < 1e-9:
        raise PlanError("the field polygon has no area")
    if area < 0:
        ring = ring[::-1]
    e = np.roll(ring, -1, axis=0) - ring
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    if (cross < -1e-9).any():
        i = int(np.flatnonzero(cross < -1e-9)[0])
        raise PlanError(f"the field polygon is not convex (at corner {(i + 1) % len(ring)}): split it into "
                        "convex fields")
    return ring


def inset(ring: np.ndarray, d: float) -> np.ndarray:
    """The convex ring shrunk by d (each edge moved inward; Sutherland-Hodgman against each half-plane)."""
    poly = [tuple(p) for p in ring]
    n = len(ring)
    for i in range(n):
        a, b = ring[i], ring[(i + 1) % n]
        t = (b - a) / np.linalg.norm(b - a)
        normal = np.array([-t[1], t[0]])  # inward for a counter-clockwise ring
        off = float(normal @ a) + d

        def side(p):
            return float(normal @ np.asarray(p)) - off

        out = []
        for j in range(len(poly)):
            p, q = poly[j], poly[(j + 1) % len(poly)]
            sp, sq = side(p), side(q)
            if sp >= 0:
                out.append(p)
            if (sp >= 0) != (sq >= 0):
                k = sp / (sp - sq)
                out.append((p[0] + k * (q[0] - p[0]), p[1] + k * (q[1] - p[1])))
        poly = out
        if len(poly) < 3:
            return np.empty((0, 2))
    return np.array(poly)


def rows(inner: np.ndarray, angle: float, width: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Row (start, end) points, alternating direction, across the inner polygon along `angle`."""
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, s], [-s, c]])  # world -> row frame (rows along +x')
    local = inner @ rot.T
    y_lo, y_hi = local[:, 1].min(), local[:, 1].max()
    if y_hi - y_lo < width:
        offsets = [0.5 * (y_lo + y_hi)]
    else:
        first, last = y_lo + width / 2, y_hi - width / 2
        offsets = list(first + width * np.arange(int(math.floor((last - first) / width + 1e-9)) + 1))
        if last - offsets[-1] > 0.05 * width:  # the last row closes up to the edge (a narrower spacing)
            offsets.append(last)
    out = []
    for k, yr in enumerate(offsets):
        xs = []
        m = len(local)
        for i in range(m):
            (ax, ay), (bx, by) = local[i], local[(i + 1) % m]
            if (ay - yr) * (by - yr) <= 0 and ay != by:
                xs.append(ax + (yr - ay) * (bx - ax) / (by - ay))
        if len(xs) < 2 or max(xs) - min(xs) < 1e-6:
            continue
        a, b = np.array([min(xs), yr]), np.array([max(xs), yr])
        if k % 2:
            a, b = b, a
        out.append((a @ rot, b @ rot))
    return out


def plan(inp: StrategyInput) -> DensePath:
    if inp.implement_width_m is None:
        raise PlanError("implement_width_m is needed: the swath of one row")
    v = inp.vehicle
    width = inp.implement_width_m
    ring = field_polygon(inp)
    margins = inp.params.search_turn_radius_margins()
    default_headland = v.min_turn_radius_m * margins[0] + v.front_m + v.width_m / 2
    headland = inp.headland_m if inp.headland_m is not None else default_headland
    inner = inset(ring, headland)
    if len(inner) < 3:
        raise PlanError(f"headland_m={headland:.2f} leaves no field to cover inside the boundary")
    edges = np.roll(ring, -1, axis=0) - ring
    longest = int(np.argmax(np.hypot(edges[:, 0], edges[:, 1])))
    angle = math.atan2(edges[longest, 1], edges[longest, 0])
    row_list = rows(inner, angle, width)
    if not row_list:
        raise PlanError("no row fits inside the headland")
    row_list = _nearest_order(row_list, inp)
    # The comfortable turning radius first (steering headroom for the tracker), the tighter one when a turn
    # does not fit at it.
    for k, margin in enumerate(margins):
        radius = v.min_turn_radius_m * margin
        try:
            pieces, warnings = _route(row_list, radius, ring, inp)
            break
        except _NoFit as exc:
            if k + 1 == len(margins):
                raise PlanError(f"the headland turn after row {exc.row} does not fit in the field (headland_m="
                                f"{headland:.2f}, row spacing {width:.2f} m, turning radius {radius:.2f} m): "
                                "widen the headland") from None
    out = densify(pieces, inp.v_forward_mps, inp.v_reverse_mps, inp.params.max_spacing_m)
    out.warnings += warnings
    out.stats.update(covered_fraction=round(covered_fraction(ring, row_list, width), 4),
                     path_length_m=round(total_length(pieces), 3), rows=float(len(row_list)),
                     headland_m=round(headland, 3), turn_radius_margin=margin)
    return out


class _NoFit(Exception):
    def __init__(self, row: int) -> None:
        self.row = row


def _route(row_list, radius: float, ring, inp: StrategyInput) -> tuple[list[Piece], list[str]]:
    """The pieces at one turning radius: the lead from the start, rows, headland turns. Each row is entered
    along up to `row_run_in_m` of straight in the headland (the turn ends that much before it, shortened to
    what fits) so the tracker is settled off the turn where the row starts, and the last row runs out as far
    so the vehicle comes to rest beyond it. _NoFit(row) when the turn after that row does not fit."""
    v, static, run = inp.vehicle, inp.context, inp.params.row_run_in_m
    outline = outline_samples(v, 0.5)
    runs = (run, run / 2, 0.0) if run > 0.0 else (0.0,)
    pieces: list[Piece] = []
    warnings: list[str] = []

    def entered(i: int, connect) -> tuple[float, list[Piece] | None]:
        """The longest run-in before row i that `connect(lead pose)` reaches, and the connection."""
        x, y, psi = _row_pose(row_list[i])
        for lead in runs:
            pose = (x - lead * math.cos(psi), y - lead * math.sin(psi), psi)
            if lead and not _straight_inside(pose, lead, ring, outline, inp, static):
                continue
            found = connect(pose)
            if found is not None:
                return lead, found
        return 0.0, None

    start = (inp.start.x, inp.start.y, inp.start.psi)
    lead = 0.0
    if inp.start.psi is not None and math.dist(start[:2], _row_pose(row_list[0])[:2]) > 0.05:
        lead, join = entered(0, lambda pose: _connect(start, pose, radius, inp, static, ring=None, outline=outline))
        if join is None:
            warnings.append("no clear Reeds-Shepp connection from the start to the first row: the path starts at it")
        else:
            pieces += join
    for i, (a, b) in enumerate(row_list):
        pose = _row_pose((a, b))
        length = float(np.linalg.norm(b - a))
        if i + 1 == len(row_list):  # the run-out: the vehicle brakes to rest past the last row, not on it
            end = (float(b[0]), float(b[1]), pose[2])
            length += next((r for r in runs if not r or _straight_inside(end, r, ring, outline, inp, static)), 0.0)
        c, s_ = math.cos(pose[2]), math.sin(pose[2])
        pieces.append(Piece(pose[0] - lead * c, pose[1] - lead * s_, pose[2], lead + length, 0.0, 1))
        if inp.out_of_time():
            raise PlanError(f"the time budget ({inp.params.time_budget_s:g} s) ran out after row {i} of "
                            f"{len(row_list)}")
        if i + 1 < len(row_list):
            end = (float(b[0]), float(b[1]), pose[2])
            spacing = float(np.linalg.norm(row_list[i + 1][0] - b))
            lead, turn = entered(i + 1, lambda target: _connect(end, target, radius, inp, static, ring=ring,
                                                                 outline=outline, loop=spacing >= 2 * radius - 1e-9))
            if turn is None:
                raise _NoFit(i)
            pieces += turn
    return pieces, warnings


def _straight_inside(pose, length: float, ring, outline, inp: StrategyInput, static) -> bool:
    """A forward straight of `length` from `pose` keeps the footprint inside the field and clear of the world."""
    x, y, psi = sample_poses([Piece(*pose, length, 0.0, 1)], 0.5)
    if not _inside(ring, outline, x, y, psi):
        return False
    x, y, psi = sample_poses([Piece(*pose, length, 0.0, 1)], inp.params.max_spacing_m)
    return bool(footprint_clearance(static, inp.vehicle, x, y, psi).min() >= inp.params.clearance_margin_m)


def _row_pose(row) -> tuple[float, float, float]:
    a, b = row
    return float(a[0]), float(a[1]), math.atan2(b[1] - a[1], b[0] - a[0])


def _nearest_order(row_list, inp: StrategyInput):
    """Start from the row end nearest the vehicle: the rows in order or reversed, each row either way."""
    options = []
    for ordered in (row_list, row_list[::-1]):
        for flip in (False, True):
            rs = [(b, a) if flip else (a, b) for a, b in ordered]
            options.append((math.dist((inp.start.x, inp.start.y), rs[0][0]), rs))
    return min(options, key=lambda o: o[0])[1]


def _connect(a, b, radius, inp: StrategyInput, static, ring, outline, loop: bool = False):
    """The shortest clear word from a to b (footprint inside the field when `ring` is given). `loop`: try
    forward words first (the row spacing allows a loop turn); a vehicle that cannot reverse gets only those."""
    can_reverse = inp.vehicle.max_reverse_speed_mps > 0.0
    tries = [True, False] if loop and can_reverse else [not can_reverse]
    for forward_only in tries:
        for pieces in reeds_shepp.connections(a, b, radius, forward_only=forward_only, limit=8):
            x, y, psi = sample_poses(pieces, 0.5)
            if ring is not None and not _inside(ring, outline, x, y, psi):
                continue
            x, y, psi = sample_poses(pieces, inp.params.max_spacing_m)
            if footprint_clearance(static, inp.vehicle, x, y, psi).min() < inp.params.clearance_margin_m:
                continue
            return pieces
    return None


def _inside(ring, outline, x, y, psi) -> bool:
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    px = x[:, None] + c * outline[:, 0] - s * outline[:, 1]
    py = y[:, None] + s * outline[:, 0] + c * outline[:, 1]
    return bool(points_in_polygon(px, py, ring).all())


def covered_fraction(ring: np.ndarray, row_list, width: float) -> float:
    cell = width / 10
    (x0, y0), (x1, y1) = ring.min(axis=0), ring.max(axis=0)
    scale = max(1.0, math.sqrt((x1 - x0) * (y1 - y0) / cell ** 2 / 400_000))  # at most ~400k cells
    cell *= scale
    xs = np.arange(x0 + cell / 2, x1, cell)
    ys = np.arange(y0 + cell / 2, y1, cell)
    gx, gy = np.meshgrid(xs, ys)
    inside = points_in_polygon(gx, gy, ring)
    covered = np.zeros_like(inside)
    for a, b in row_list:
        t = (b - a) / np.linalg.norm(b - a)
        rel_x, rel_y = gx - a[0], gy - a[1]
        along = rel_x * t[0] + rel_y * t[1]
        across = -rel_x * t[1] + rel_y * t[0]
        covered |= (np.abs(across) <= width / 2) & (along >= 0) & (along <= np.linalg.norm(b - a))
    return float((covered & inside).sum() / max(inside.sum(), 1))
