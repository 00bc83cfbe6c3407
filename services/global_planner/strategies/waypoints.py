"""The `waypoints` strategy: sparse waypoints -> dense path with filleted corners.

The start and the waypoints form a polyline; `directions[i]` is the travel
direction of the leg ending at waypoint i. Consecutive legs of one direction
form a segment; a direction change (cusp) ends the segment at that waypoint
and the next segment starts there, so the cusp point appears twice, once per
segment. Inside a segment every corner is replaced by a circular fillet of
radius R = min_turn_radius_m x turn_radius_margin tangent to both legs
(tangent length T = R tan(|alpha| / 2) for a turn of alpha). Where the legs
are too short for that, the legs are shared between their two corners in
proportion to what each needs and the fillet shrinks to fit; a radius below
the vehicle's minimum turning radius is kept but reported as a warning.

Points lie at equal spacing <= max_spacing_m within each line or arc. Heading
`psi` is the body heading (travel heading + pi on reverse segments); `kappa`
is the path's signed curvature along the travel direction (d psi / ds, left
positive), so the steering curvature tan(delta) / wheelbase is direction x kappa.
Waypoint headings (`Pose2D.psi`) are not used by this strategy. Leading
waypoints the start has already reached (within `waypoint_reached_m`, or
passed along the next leg) are dropped, the last one never (reached.py, the
rule hybrid_astar uses too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from services.global_planner.strategies.base import DensePath, PlanError, StrategyInput
from services.global_planner.strategies.reached import first_unreached
from services.global_planner.strategies.reached import reached as _reached  # noqa: F401  (tests/unit/test_waypoints_start.py)

NAME = "waypoints"
_EPS = 1e-9
_REVERSAL_RAD = 1e-3  # a corner within this of 180 degrees cannot be filleted


@dataclass(frozen=True)
class _Piece:
    """A line (kappa = 0) or an arc, starting at (x, y) with travel heading theta."""

    x: float
    y: float
    theta: float
    length: float
    kappa: float


def wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def plan(inp: StrategyInput) -> DensePath:
    pts = [(inp.start.x, inp.start.y)] + [(w.x, w.y) for w in inp.waypoints]
    dirs = [0] + list(inp.directions)
    out = DensePath()
    # A waypoint on the previous point (scenarios often list the start again) makes a
    # zero-length leg with no direction of travel: drop it, silently.
    kept_pts, kept_dirs = [pts[0]], [0]
    for i in range(1, len(pts)):
        if math.dist(pts[i], kept_pts[-1]) < _EPS:
            continue
        kept_pts.append(pts[i])
        kept_dirs.append(dirs[i])
    if len(kept_pts) > 2:
        first_kept = 1 + first_unreached(kept_pts[0], kept_pts[1:], inp.params.waypoint_reached_m)
        kept_pts, kept_dirs = kept_pts[:1] + kept_pts[first_kept:], kept_dirs[:1] + kept_dirs[first_kept:]
    if len(kept_pts) < 2:
        raise PlanError("every waypoint coincides with the start: nothing to plan")
    r_min = inp.vehicle.min_turn_radius_m
    r_want = r_min * inp.params.turn_radius_margin
    segment_id = 0
    first = 1
    while first < len(kept_pts):
        last = first
        while last + 1 < len(kept_pts) and kept_dirs[last + 1] == kept_dirs[first]:
            last += 1
        direction = kept_dirs[first]
        corner_pts = kept_pts[first - 1:last + 1]
        pieces = _segment_pieces(corner_pts, r_want, r_min, out.warnings, first - 1)
        v = inp.v_forward_mps if direction > 0 else inp.v_reverse_mps
        _sample(pieces, corner_pts[-1], direction, segment_id, v, inp.params.max_spacing_m, out)
        segment_id += 1
        first = last + 1
    return out


def _segment_pieces(pts: list[tuple[float, float]], r_want: float, r_min: float,
                    warnings: list[str], index0: int) -> list[_Piece]:
    """Lines and fillet arcs of one same-direction polyline."""
    n_legs = len(pts) - 1
    heading = [math.atan2(pts[j + 1][1] - pts[j][1], pts[j + 1][0] - pts[j][0]) for j in range(n_legs)]
    length = [math.dist(pts[j], pts[j + 1]) for j in range(n_legs)]
    # alpha[j], tangent[j]: the corner at pts[j] (j = 1 .. n_legs - 1); the ends have none.
    alpha = [0.0] * (n_legs + 1)
    need = [0.0] * (n_legs + 1)
    for j in range(1, n_legs):
        alpha[j] = wrap(heading[j] - heading[j - 1])
        if abs(alpha[j]) > math.pi - _REVERSAL_RAD:
            raise PlanError(
                f"the route turns back on itself at waypoints[{index0 + j - 1}] without a direction change; "
                "make it a cusp with directions (+1 then -1) or add a waypoint to turn around"
            )
        if abs(alpha[j]) > _EPS:
            need[j] = r_want * math.tan(abs(alpha[j]) / 2)
    # Each leg is shared by the corners at its two ends, in proportion to their needs.
    share_end = [0.0] * n_legs  # what leg j gives the corner at its end (pts[j + 1])
    share_start = [0.0] * n_legs  # ... and the corner at its start (pts[j])
    for j in range(n_legs):
        a, b = need[j], need[j + 1]
        scale = min(1.0, length[j] / (a + b)) if a + b > 0 else 1.0
        share_start[j], share_end[j] = a * scale, b * scale
    tangent = [0.0] * (n_legs + 1)
    radius = [0.0] * (n_legs + 1)
    for j in range(1, n_legs):
        if need[j] == 0.0:
            continue
        tangent[j] = min(need[j], share_end[j - 1], share_start[j])
        radius[j] = tangent[j] / math.tan(abs(alpha[j]) / 2)
        if radius[j] < r_min - 1e-9:
            warnings.append(
                f"corner at waypoints[{index0 + j - 1}]: fillet radius {radius[j]:.2f} m is below the "
                f"minimum turning radius {r_min:.2f} m (legs too short)"
            )
    pieces: list[_Piece] = []
    for j in range(n_legs):
        ux, uy = math.cos(heading[j]), math.sin(heading[j])
        start = tangent[j]
        end = length[j] - tangent[j + 1]
        sx, sy = pts[j][0] + ux * start, pts[j][1] + uy * start
        if end - start > _EPS:
            pieces.append(_Piece(sx, sy, heading[j], end - start, 0.0))
        k = j + 1
        if k < n_legs and tangent[k] > _EPS:
            ax, ay = pts[j][0] + ux * end, pts[j][1] + uy * end
            turn = alpha[k]
            pieces.append(_Piece(ax, ay, heading[j], radius[k] * abs(turn), math.copysign(1.0 / radius[k], turn)))
    return pieces


def _point_on(p: _Piece, s: float) -> tuple[float, float, float]:
    """Position and travel heading at arc length s along a piece."""
    if p.kappa == 0.0:
        return p.x + s * math.cos(p.theta), p.y + s * math.sin(p.theta), p.theta
    theta = p.theta + p.kappa * s
    r = 1.0 / p.kappa  # signed: the centre is r to the left of the start
    return p.x + r * (math.sin(theta) - math.sin(p.theta)), p.y - r * (math.cos(theta) - math.cos(p.theta)), theta


def _sample(pieces: list[_Piece], end: tuple[float, float], direction: int, segment_id: int,
            v_max: float, spacing: float, out: DensePath) -> None:
    flip = math.pi if direction < 0 else 0.0
    theta_end = pieces[-1].theta + pieces[-1].kappa * pieces[-1].length if pieces else 0.0

    def emit(x: float, y: float, theta: float, kappa: float) -> None:
        out.x.append(x)
        out.y.append(y)
        out.psi.append(wrap(theta + flip))
        out.kappa.append(kappa)
        out.v_max.append(v_max)
        out.direction.append(direction)
        out.segment_id.append(segment_id)

    for p in pieces:
        n = max(math.ceil(p.length / spacing - 1e-9), 1)
        for i in range(n):
            x, y, theta = _point_on(p, p.length * i / n)
            emit(x, y, theta, p.kappa)
    emit(end[0], end[1], theta_end, 0.0)
