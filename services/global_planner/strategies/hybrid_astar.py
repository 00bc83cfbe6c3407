"""The `hybrid_astar` strategy: a search over the world raster with the vehicle's motion primitives.

Per leg (start -> each waypoint in turn; a waypoint without `psi` is reached
heading along the line from the previous pose; leading waypoints the start has
already reached are dropped by the rule the waypoints strategy uses, reached.py):

- **Turning radius.** The primitives turn at min turning radius x
  `search_turn_radius_margin` (1.25): the tightest arc of the plan then needs
  tan(delta) at 1/1.25 of the lock's, headroom the tracker corrects with (at
  1.05 the parking robot held 0.46 of the 0.58 rad its reverse arc needed, its
  lock 0.6, and entered the bay skewed). A leg with no path at it (or one
  needing `_MANY_CUSPS` direction changes, where the tighter one may need
  fewer) is searched again at `search_turn_radius_fallback_margin` (1.05); the
  first search then gets half the expansions and of the time. One context
  per radius (`setup`). Cost of a fallback: the failed search first (the
  bench's uturn_fallback: ~8,500 expansions spent at 1.25 before 1.05 finds it).
- **State and primitives.** A node is a rear-axle pose (continuous x, y; the
  heading on a lattice of `n_bins` headings offset by the start heading). Six
  primitives (left, straight, right at the search radius; forward and, when the vehicle can, reverse) each
  run one heading bin of arc (length R x 2 pi / n_bins), so headings stay on the
  lattice and the sampled collision points of every (bin, primitive) are
  precomputed per leg. Duplicate detection on (x, y, heading bin) cells of one
  primitive length.
- **Costs.** Length, x `reverse_penalty` in reverse, + `direction_change_penalty_m`
  per change of direction, + a little for steering and for changing it, +
  proximity: per metre up to `clearance_cost` more, rising linearly as the
  outline's nearest cell comes from `preferred_clearance_m` to the nearest the
  search may go (a per-cell map from the distance field, `setup`), so a route
  keeps a margin where there is room and a tight bay costs at most
  1 + clearance_cost per metre.
- **Collisions.** The footprint's outline is sampled at the validator's
  points (footprint.outline_samples) every raster cell along each primitive;
  each point must lie on the per-world free map (`setup`: the cells whose
  clearance is at least the margin, validate.py's criterion). An obstacle can
  only get inside the outline by crossing it, and the start is checked whole,
  so the densified path passes validate.py's full footprint check (which the
  core runs on every plan). Circles on the long axis were tried first: they
  overhang the ends of a car by half a metre, which shuts a bay whose back wall
  is 0.5 m behind the bumper. The rear axle keeps out of the avoid regions.
- **Direction of the search.** It grows from the end the world boxes in more
  (the occupied share of a disk of one vehicle length round the footprint,
  `_confinement`): a bay is searched out of, and the analytic expansion then
  finishes in the open aisle. Searching backward, a forward primitive is driven
  in reverse (costed so), and the result is reversed in time.
- **Heuristic.** 1.3 x max(Euclidean distance, an 8-connected Dijkstra cost
  to the goal on a coarse grid of cells a disk of the footprint's inscribed
  radius fits, each metre priced 1 + the proximity cost estimated from the
  body's half-width, computed per leg by grid_search.py; within a few turning
  radii of the goal also the obstacle-free Reeds-Shepp length, so a turnaround
  is priced), + for a node that is reversing min(h x (reverse_penalty - 1),
  direction_change_penalty_m): it must reverse all the way or pay a cusp.
  Without that term a vehicle stopped 0.45 m before pallets (every replan after
  'blocked' starts so) expanded 18,495 nodes of reversing towards the goal
  before it took the cusp; without the proximity in the grid the search
  flooded every gap narrower than the preference. A start the Dijkstra cannot
  reach is refused at once as unreachable.
- **Analytic expansion.** Ever more often as the goal nears, the four shortest
  Reeds-Shepp words (reeds_shepp.py) from the node to the exact goal pose, up
  to six turning radii long and without a stub (a run of one direction shorter
  than a primitive), are costed as the search costs (proximity included) and
  the cheapest clear one ends the search.
- **Smoothing.** Within each run of one direction, a chain of primitives is
  replaced by a cheaper (the search's cost, proximity included: a shortcut does
  not cut back to the wall) single-direction Reeds-Shepp word between two of its
  poses when that word is collision-free (checked the same way), so the
  curvature stays within the limit and the path stays clear.
- **Final straight.** The last waypoint is approached along a straight of
  `final_straight_m` on its heading (forward, else in reverse) when that
  straight is clear and the leg is longer than twice it; the search ends at the
  straight's start. A path that turned in its last 0.18 m had the AMR arrive
  0.3 rad off (the local planner completes on position).

- **A start nearer the world than the search goes** (a vehicle stopped by a
  blockage, or held beside a car, always starts close to it): if its
  footprint is clear, the path first leaves it by the shortest straight or arc
  at the search radius, forward or reverse, at most a vehicle length, along
  which the footprint never comes nearer than at the start (`escape`; the way it
  came in is such a move), and the search starts where that ends. validate.py
  accepts such a first segment.

- **The loop is compiled** (lattice_search.py): pop, duplicate cells, the lookups, the heuristic and the
  pushes run in one numba kernel, which returns to Python for the analytic expansions and the time budget.

It gives up (PlanError, the reason names it) on a start or goal inside an
obstacle, a start it cannot leave, an unreachable goal, or the time budget /
expansion cap spent (at both radii: both reasons).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from common.vehicle import VehicleProfile
from common.world import StaticMap
from services.global_planner.footprint import footprint_clearance, outline_samples
from services.global_planner.strategies import grid_search, lattice_search, reeds_shepp
from services.global_planner.strategies.base import DensePath, PlanError, PlannerParams, StrategyInput
from services.global_planner.strategies.grid_search import cost_to_go, rows_free, rows_worst
from services.global_planner.strategies.pieces import Piece, densify, sample_poses, total_length, wrap
from services.global_planner.strategies.reached import first_unreached
from services.global_planner.validate import validation_resolution

NAME = "hybrid_astar"
SEES_WORLD = True

_STEER_COST = 0.05  # per metre of turning, and per change of steering: prefers straight, calm paths
_ANALYTIC_SPACING = 2.0  # try the analytic expansion every h / (this x primitive length) expansions ...
_ANALYTIC_MAX_INTERVAL = 16  # ... but at least this often
_ANALYTIC_WORDS = 4  # the shortest this many Reeds-Shepp words are checked per attempt
_ANALYTIC_MAX_RADII = 6.0  # an analytic connection longer than this many turning radii is not taken (the
# search goes on): a long Reeds-Shepp word ignores the costs that shape the search's paths
_CONFINED_MARGIN = 0.1  # search backward when the goal's confinement exceeds the start's by this
_RS_HEURISTIC_RADII = 6.0  # within this many turning radii (grid distance) the heuristic adds Reeds-Shepp
_H_WEIGHT = 1.3  # heuristic weight (> 1: fewer expansions, paths a little longer)


@dataclass(frozen=True)
class Context:
    """What one world and vehicle need: the raster, its inflated map, the lattice, the coarse heuristic grid."""

    static: StaticMap
    free: np.ndarray  # cells an outline point may occupy (clearance >= margin)
    proximity: np.ndarray  # per cell: 0 (clearance >= preferred) .. 1 (the nearest `free` allows); inf off `free`
    outline: np.ndarray  # (n, 2) footprint outline points, rear-axle frame
    radius: float  # the search's turning radius
    margin: float  # radius / the vehicle's min turning radius
    n_bins: int
    step: float  # primitive length
    coarse_cost: np.ndarray  # heuristic grid: cost per metre (1 + the proximity estimate); inf where no disk
    # of the inscribed radius fits
    coarse_cell: float
    coarse_west: float
    coarse_north: float
    can_reverse: bool


def setup(world, vehicle: VehicleProfile, params: PlannerParams) -> tuple[Context, ...]:
    """One context per turning radius the search may try (params.search_turn_radius_margins), in order."""
    return tuple(_context(world, vehicle, params, m) for m in params.search_turn_radius_margins())


def _context(world, vehicle: VehicleProfile, params: PlannerParams, margin: float) -> Context:
    res = validation_resolution(vehicle)
    static = world.raster(res)
    outline = outline_samples(vehicle, res)
    radius = vehicle.min_turn_radius_m * margin
    clear = static.distance_m - math.sqrt(0.5) * res
    nearest = params.clearance_margin_m + check_slack(outline, res, radius)
    free = clear >= nearest
    span = params.preferred_clearance_m - nearest
    proximity = np.clip((params.preferred_clearance_m - clear) / span, 0.0, 1.0) if span > 0 else np.zeros(clear.shape)
    # float64 whatever the raster's dtype (its float32 values exactly): the kernels have one signature to warm
    proximity = np.ascontiguousarray(np.where(free, proximity, np.inf), dtype=np.float64)
    step_wanted = max(2.0 * res, 0.1)
    n_bins = int(min(max(round(2 * math.pi * radius / step_wanted), 16), 72))
    step = radius * 2 * math.pi / n_bins
    cell = step
    rows, cols = static.shape
    height, width = rows * res, cols * res
    c_rows, c_cols = int(math.ceil(height / cell)), int(math.ceil(width / cell))
    xs = static.west_x + (np.arange(c_cols) + 0.5) * cell
    ys = static.north_y - (np.arange(c_rows) + 0.5) * cell
    r_idx, c_idx = static.cell_of(np.repeat(xs[None, :], c_rows, 0), np.repeat(ys[:, None], c_cols, 1))
    dist = static.distance_m[np.clip(r_idx, 0, rows - 1), np.clip(c_idx, 0, cols - 1)]
    inscribed = min(vehicle.width_m / 2, vehicle.rear_overhang_m, vehicle.front_m)
    slack = cell * math.sqrt(0.5) + res * math.sqrt(2.0)  # a relaxation: never blocks a pose the search allows
    coarse_free = dist >= inscribed + params.clearance_margin_m - slack
    # The proximity the search will pay, estimated from the half-width (the side of the body passes the
    # nearest obstacle in a gap); inadmissible by at most the overhang behind the axle, like the weight.
    coarse_clear = dist - math.sqrt(0.5) * res - vehicle.width_m / 2
    coarse_near = np.clip((params.preferred_clearance_m - coarse_clear) / span, 0.0, 1.0) if span > 0 else 0.0
    # float32 as the raster's distances are (common/world.py); without a span its 1s and infs are exact in it
    coarse_cost = np.where(coarse_free, 1.0 + params.clearance_cost * coarse_near, np.inf).astype(np.float32)
    return Context(static=static, free=free, proximity=proximity, outline=outline, radius=radius, margin=margin,
                   n_bins=n_bins, step=step,
                   coarse_cost=coarse_cost, coarse_cell=cell, coarse_west=static.west_x,
                   coarse_north=static.north_y, can_reverse=vehicle.max_reverse_speed_mps > 0.0)


def warm_up() -> None:
    """Compile (or load from numba's disk cache) the search's kernels, once per process, before any plan."""
    grid_search.warm_up()
    lattice_search.warm_up()


def check_slack(outline: np.ndarray, res: float, radius: float) -> float:
    """How much nearer the world a point the validator checks may be than the nearest point the search checked.

    The search checks outline points at poses every `res` along its arcs; a point of a pose between two of
    them is within (res / 2)(1 + r / R) of a checked one (r: the outline's farthest point from the rear
    axle), and two points that close may read distances up to one cell diagonal further apart.
    """
    r_far = float(np.hypot(outline[:, 0], outline[:, 1]).max())
    return 0.5 * res * (1.0 + r_far / radius) + math.sqrt(2.0) * res


def _has_stub(pieces: list[Piece], min_run_m: float) -> bool:
    """A word with a run of one direction shorter than a primitive (a centimetre's reverse before driving on)
    is legal but no one would drive it: the search goes on instead."""
    runs, last = [], 0
    for p in pieces:
        if runs and p.direction == last:
            runs[-1] += p.length
        else:
            runs.append(p.length)
            last = p.direction
    return len(runs) > 1 and min(runs) < min_run_m


def plan(inp: StrategyInput) -> DensePath:
    contexts: tuple[Context, ...] = inp.context
    if inp.start.psi is None:
        raise PlanError("start.psi is needed: the search starts from a pose")
    pose = (inp.start.x, inp.start.y, inp.start.psi)
    pieces: list[Piece] = []
    stats = {"expanded_nodes": 0.0, "analytic_attempts": 0.0, "turn_radius_margin": contexts[0].margin,
             "radius_fallbacks": 0.0}
    last = len(inp.waypoints) - 1
    first = first_unreached(pose[:2], [(w.x, w.y) for w in inp.waypoints], inp.params.waypoint_reached_m)
    for i in range(first, last + 1):
        w = inp.waypoints[i]
        psi = w.psi if w.psi is not None else math.atan2(w.y - pose[1], w.x - pose[0])
        goal = (w.x, w.y, psi)
        if math.hypot(goal[0] - pose[0], goal[1] - pose[1]) < 1e-6 and abs(wrap(goal[2] - pose[2])) < 1e-6:
            continue
        pieces += _plan_leg(contexts, inp, pose, goal, f"waypoints[{i}]", i == last, stats, first_leg=not pieces)
        pose = goal
    if not pieces:
        raise PlanError("every waypoint is the start pose: nothing to plan")
    out = densify(pieces, inp.v_forward_mps, inp.v_reverse_mps, inp.params.max_spacing_m)
    out.stats.update(stats)
    out.stats["direction_changes"] = float(sum(a != b for a, b in zip(out.direction, out.direction[1:])))
    return out


_MANY_CUSPS = 2  # a leg with this many direction changes at the comfortable radius is turning-limited: the
# tighter radius is tried too and taken when it needs fewer (a 2.0 m dead end: five points at 1.25 R_min, three
# at 1.05; every cusp is a stop, a steer at rest and a restart, worse than a tighter arc)


def _plan_leg(contexts, inp: StrategyInput, pose, goal, name: str, last: bool, stats: dict,
              first_leg: bool) -> list[Piece]:
    """One leg at the comfortable turning radius, else at the tighter fallback: when none is found at the
    comfortable one (a path the vehicle can just drive beats none), or when it needs _MANY_CUSPS and the tight
    one fewer. With a fallback the comfortable search gets half the expansions and of the time left, so the
    tight one still gets a search of its own."""
    p = inp.params
    errors: list[str] = []
    chosen = None  # (pieces, context, escape)
    for k, ctx in enumerate(contexts):
        tighter_left = k + 1 < len(contexts)
        cap = p.max_expansions // 2 if tighter_left else p.max_expansions
        deadline = inp.deadline
        if tighter_left and inp.clock is not None:
            deadline = inp.clock() + 0.5 * max(inp.deadline - inp.clock(), 0.0)
        try:
            found = _leg_at(ctx, inp, pose, goal, name, last, stats, first_leg, cap, deadline)
        except PlanError as exc:
            if chosen is not None:
                break  # the comfortable path stands
            if not tighter_left:
                if errors:  # both reasons: what stopped the comfortable radius, then the tight one
                    exc = PlanError(f"{errors[0]}; at {ctx.margin:g} x R_min: {exc}")
                    exc.stats = dict(stats)
                raise exc
            errors.append(f"at {ctx.margin:g} x R_min: {exc}")
            continue
        if chosen is None or _cusps(found[0]) < _cusps(chosen[0]):
            chosen = (*found, ctx, k)
        if _cusps(chosen[0]) < _MANY_CUSPS:
            break
    pieces, escape, ctx, k = chosen
    if k:
        stats["radius_fallbacks"] += 1
    if escape is not None:
        stats["escape_m"] = round(escape.length, 3)
    stats["turn_radius_margin"] = min(stats["turn_radius_margin"], ctx.margin)
    return pieces


def _cusps(pieces: list[Piece]) -> int:
    return sum(a.direction != b.direction for a, b in zip(pieces, pieces[1:]))


def _leg_at(ctx: Context, inp: StrategyInput, pose, goal, name: str, last: bool, stats: dict, first_leg: bool,
            cap: int, deadline: float) -> tuple[list[Piece], Piece | None]:
    """The leg's pieces at one context's radius, and the escape they begin with (None: the start was clear)."""
    checks = _Checks(ctx, inp)
    # The vehicle's own pose nearer the world than the search may go (stopped by a blockage): leave it first,
    # the shortest way that does not come nearer, then search from where it is clear.
    escape = checks.escape(pose) if first_leg else None
    begin = escape.end() if escape is not None else pose
    straight = checks.final_straight(begin, goal) if last else None
    target = goal if straight is None else (straight.x, straight.y, straight.psi)
    leg = _Leg(ctx, inp, begin, target, name, stats, named=goal, cap=cap, deadline=deadline)
    pieces = ([escape] if escape is not None else []) + leg.smooth(leg.search()) \
        + ([straight] if straight is not None else [])
    return pieces, escape


class _Checks:
    """Collision and proximity checks of poses and pieces against one request's world and avoid regions."""

    backward = False  # a search grown from its goal costs its primitives in reverse (_Leg)

    def __init__(self, ctx: Context, inp: StrategyInput) -> None:
        self.ctx, self.inp = ctx, inp
        self.avoid = np.array([(r.x, r.y, r.radius_m) for r in inp.avoid], dtype=float).reshape(-1, 3)

    def final_straight(self, start, goal) -> Piece | None:
        """The straight into the goal along its heading (forward first, else in reverse), `final_straight_m`
        long, when it and the pose it starts from are clear and the leg is long enough to need one: a path
        that turns in its last few centimetres arrives off its heading (the local planner completes on
        position)."""
        a = self.inp.params.final_straight_m
        if a <= 0.0 or math.hypot(goal[0] - start[0], goal[1] - start[1]) <= 2.0 * a:
            return None
        for d in (1, -1) if self.ctx.can_reverse else (1,):
            piece = Piece(goal[0] - d * a * math.cos(goal[2]), goal[1] - d * a * math.sin(goal[2]), goal[2],
                          a, 0.0, d)
            if self.pieces_clear([piece]):
                return piece
        return None

    def escape(self, pose) -> Piece | None:
        """None when the search may start at `pose`; else the shortest straight or arc at the search radius,
        forward or reverse, at most one vehicle length, along which the footprint never comes nearer the world
        than at `pose` (less half a cell) and which ends where the search may go: a vehicle stopped close to a
        blockage leaves the way it came. PlanError when the pose is inside an obstacle or no such move exists."""
        x, y, psi = pose
        if self.poses_clear(np.array([x]), np.array([y]), np.array([psi])):
            return None
        ctx, v, res = self.ctx, self.inp.vehicle, self.ctx.static.resolution_m
        where = f"start ({x:.2f}, {y:.2f}, psi {psi:.2f})"
        start_clear = float(footprint_clearance(ctx.static, v, [x], [y], [psi])[0])
        if start_clear <= 0.0:
            raise PlanError(f"{where} is inside an obstacle: the footprint overlaps the world")
        if not self._axle_clear(np.array([x]), np.array([y])).all():
            raise PlanError(f"{where} lies in a region to avoid")
        step = res / 2
        s = step * np.arange(1, int(math.ceil(v.length_m / step)) + 1)
        best: Piece | None = None
        for d in (1, -1) if ctx.can_reverse else (1,):
            for c in (0.0, 1.0 / ctx.radius, -1.0 / ctx.radius):
                px, py, ppsi = Piece(x, y, psi, v.length_m, c, d).at(s)
                ok = (footprint_clearance(ctx.static, v, px, py, ppsi) >= start_clear - 0.5 * res) \
                    & self._axle_clear(px, py)
                n_ok = int(np.argmin(ok)) if not ok.all() else len(s)  # the move is good up to here
                ox, oy = self._outline_at(px[:n_ok], py[:n_ok], ppsi[:n_ok])
                st = ctx.static
                clear = rows_free(ctx.free, st.west_x, st.north_y, st.resolution_m, ox, oy)
                if clear.any():
                    length = float(s[int(np.argmax(clear))])
                    if best is None or length < best.length - 1e-9:
                        best = Piece(x, y, psi, length, c, d)
        if best is None:
            slack = check_slack(ctx.outline, res, ctx.radius)
            raise PlanError(f"{where}: the footprint is {start_clear:.2f} m from an obstacle, nearer than the search "
                            f"goes (clearance_margin_m + {slack:.2f} m), and no straight or arc of up to "
                            f"{v.length_m:g} m leaves it without coming nearer")
        return best

    def _axle_clear(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if not len(self.avoid):
            return np.ones(np.shape(x), dtype=bool)
        ok = np.ones(np.shape(x), dtype=bool)
        for ax, ay, r in self.avoid:
            ok &= (x - ax) ** 2 + (y - ay) ** 2 >= r * r
        return ok

    def _outline_at(self, x: np.ndarray, y: np.ndarray, psi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(poses, outline points) arrays of the outline's world points."""
        ox, oy = self.ctx.outline[:, 0], self.ctx.outline[:, 1]
        c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
        return (np.ascontiguousarray(x[:, None] + c * ox - s * oy, dtype=float),
                np.ascontiguousarray(y[:, None] + s * ox + c * oy, dtype=float))

    def poses_clear(self, x: np.ndarray, y: np.ndarray, psi: np.ndarray) -> bool:
        if not self._axle_clear(x, y).all():
            return False
        px, py = self._outline_at(x, y, psi)
        s = self.ctx.static
        return bool(rows_free(self.ctx.free, s.west_x, s.north_y, s.resolution_m,
                              px.reshape(1, -1), py.reshape(1, -1))[0])

    def pieces_clear(self, pieces: list[Piece]) -> bool:
        return self.pieces_cost(pieces) < math.inf

    def pieces_cost(self, pieces: list[Piece]) -> float:
        """What the search would pay for the pieces (length, x reverse_penalty in reverse, the cusps, the
        proximity cost per metre), inf when they are not clear."""
        # Coarse first: most candidate connections hit something, and a few poses show it.
        x, y, psi = sample_poses(pieces, max(0.5, 4 * self.ctx.static.resolution_m))
        if not self.poses_clear(x, y, psi):
            return math.inf
        p, s = self.inp.params, self.ctx.static
        cost = p.direction_change_penalty_m * sum(a.direction != b.direction for a, b in zip(pieces, pieces[1:]))
        for q in pieces:
            x, y, psi = sample_poses([q], s.resolution_m)
            if not self._axle_clear(x, y).all():
                return math.inf
            px, py = self._outline_at(x, y, psi)
            near = rows_worst(self.ctx.proximity, s.west_x, s.north_y, s.resolution_m, px, py)
            if not np.isfinite(near).all():
                return math.inf
            factor = p.reverse_penalty if (q.direction < 0) != self.backward else 1.0
            cost += q.length * (factor + p.clearance_cost * float(near.mean()))
        return cost


class _Leg(_Checks):
    """One search from a pose to a goal pose."""

    def __init__(self, ctx: Context, inp: StrategyInput, start, goal, goal_name: str, stats: dict,
                 named=None, cap: int | None = None, deadline: float | None = None) -> None:
        """`named`: the pose the refusals name when the search aims elsewhere (the final straight's start);
        `cap`, `deadline`: this search's share of max_expansions and of the time budget."""
        super().__init__(ctx, inp)
        self.stats = stats
        self.cap = inp.params.max_expansions if cap is None else cap
        self.deadline = inp.deadline if deadline is None else deadline
        self.goal_name, self.real_goal = goal_name, named if named is not None else goal
        self._check_pose("start", start)
        self._check_pose(goal_name, goal)
        # Search from the end boxed in by the world: the hard manoeuvre is near it, and the analytic
        # expansion then finishes in the open (a bay is searched out of, not into). The result is reversed
        # in time. A vehicle that cannot reverse searches forward (its time reversal would be reverse-only).
        self.backward = (ctx.can_reverse and self._confinement(goal) > self._confinement(start)
                         + _CONFINED_MARGIN)
        self.start, self.goal = (goal, start) if self.backward else (start, goal)
        self.h_grid = self._heuristic_grid()

    # -- checks --------------------------------------------------------------------------------
    def _check_pose(self, name: str, pose) -> float:
        """The pose's footprint clearance; PlanError when the search may not start or end there."""
        margin = self.inp.params.clearance_margin_m
        clear = float(footprint_clearance(self.ctx.static, self.inp.vehicle, [pose[0]], [pose[1]], [pose[2]])[0])
        where = f"({pose[0]:.2f}, {pose[1]:.2f}, psi {pose[2]:.2f})"
        if clear < 0.0:
            raise PlanError(f"{name} {where} is inside an obstacle: the footprint overlaps the world")
        if clear < margin:
            raise PlanError(f"{name} {where}: the footprint is {max(clear, 0.0):.2f} m from an obstacle, "
                            f"less than clearance_margin_m={margin}")
        if not self._axle_clear(np.array([pose[0]]), np.array([pose[1]])).all():
            raise PlanError(f"{name} {where} lies in a region to avoid")
        if not self.poses_clear(np.array([pose[0]]), np.array([pose[1]]), np.array([pose[2]])):
            slack = check_slack(self.ctx.outline, self.ctx.static.resolution_m, self.ctx.radius)
            raise PlanError(f"{name} {where}: the footprint is {clear:.2f} m from an obstacle; the search needs "
                            f"clearance_margin_m + {slack:.2f} m (its check spacing) to reach it")
        return clear

    def _confinement(self, pose) -> float:
        """The occupied share of the disk of one vehicle length round the footprint's centre."""
        v, st = self.inp.vehicle, self.ctx.static
        mid = (v.front_m - v.rear_overhang_m) / 2
        cx, cy = pose[0] + mid * math.cos(pose[2]), pose[1] + mid * math.sin(pose[2])
        n = max(int(math.ceil(v.length_m / st.resolution_m)), 1)
        offs = np.linspace(-v.length_m, v.length_m, 2 * n + 1)
        gx, gy = np.meshgrid(offs, offs)
        disk = gx ** 2 + gy ** 2 <= v.length_m ** 2
        return float(st.occupied_at(cx + gx[disk], cy + gy[disk]).mean())

    # -- heuristic -----------------------------------------------------------------------------
    def _coarse_cell(self, x, y):
        c = self.ctx
        col = np.floor((np.asarray(x) - c.coarse_west) / c.coarse_cell).astype(np.int64)
        row = np.floor((c.coarse_north - np.asarray(y)) / c.coarse_cell).astype(np.int64)
        return row, col

    def _heuristic_grid(self) -> np.ndarray:
        c = self.ctx
        cost = c.coarse_cost.copy()
        rows, cols = cost.shape
        if len(self.avoid):
            xs = c.coarse_west + (np.arange(cols) + 0.5) * c.coarse_cell
            ys = c.coarse_north - (np.arange(rows) + 0.5) * c.coarse_cell
            for ax, ay, r in self.avoid:
                inner = max(r - c.coarse_cell * math.sqrt(0.5), 0.0)
                cost[(xs[None, :] - ax) ** 2 + (ys[:, None] - ay) ** 2 < inner * inner] = np.inf
        gr, gc = (int(v) for v in self._coarse_cell(self.goal[0], self.goal[1]))
        sr, sc = (int(v) for v in self._coarse_cell(self.start[0], self.start[1]))
        if not (0 <= gr < rows and 0 <= gc < cols and 0 <= sr < rows and 0 <= sc < cols):
            raise PlanError(f"{self.goal_name} or the start lies outside the world's bounds")
        for r_, c_ in ((gr, gc), (sr, sc)):  # both poses were checked exactly
            cost[r_, c_] = min(cost[r_, c_], 1.0 + self.inp.params.clearance_cost)
        grid = cost_to_go(cost, gr, gc, c.coarse_cell)
        if not math.isfinite(grid[sr, sc]):
            g = self.real_goal
            raise PlanError(f"{self.goal_name} ({g[0]:.2f}, {g[1]:.2f}) is unreachable: no way round "
                            "the obstacles is wide enough for the vehicle")
        return grid

    # -- search ----------------------------------------------------------------------------------
    def search(self) -> list[Piece]:
        """The pieces from the leg's start to its goal (in driving order)."""
        pieces = self._search()
        if self.backward:
            pieces = [Piece(*q.end(), q.length, q.c, -q.direction) for q in reversed(pieces)]
        return pieces

    def _primitives(self):
        """The search's motion primitives and their poses relative to a node, per heading bin: (prims, thetas,
        rel (bin, primitive, x/y/psi, sample), the body outline's points cent_x/cent_y (bin, primitive,
        sample x outline point), bin_step)."""
        c = self.ctx
        theta0, n_bins, step = self.start[2], c.n_bins, c.step
        k = 1.0 / c.radius
        prims = [(k, 1), (0.0, 1), (-k, 1)] + ([(k, -1), (0.0, -1), (-k, -1)] if c.can_reverse else [])
        thetas = theta0 + 2 * math.pi * np.arange(n_bins) / n_bins
        n_samples = max(int(math.ceil(step / c.static.resolution_m)), 1)
        s = step * np.arange(1, n_samples + 1) / n_samples
        rel = np.empty((n_bins, len(prims), 3, n_samples))
        for j, (curv, d) in enumerate(prims):
            psi = thetas[:, None] + d * curv * s[None, :]
            if curv == 0.0:
                rel[:, j, 0] = d * s[None, :] * np.cos(thetas)[:, None]
                rel[:, j, 1] = d * s[None, :] * np.sin(thetas)[:, None]
            else:
                rel[:, j, 0] = (np.sin(psi) - np.sin(thetas)[:, None]) / curv
                rel[:, j, 1] = -(np.cos(psi) - np.cos(thetas)[:, None]) / curv
            rel[:, j, 2] = psi
        ox, oy = c.outline[:, 0], c.outline[:, 1]
        cos_r, sin_r = np.cos(rel[:, :, 2, :, None]), np.sin(rel[:, :, 2, :, None])
        shape = (n_bins, len(prims), -1)
        cent_x = np.ascontiguousarray((rel[:, :, 0, :, None] + cos_r * ox - sin_r * oy).reshape(shape))
        cent_y = np.ascontiguousarray((rel[:, :, 1, :, None] + sin_r * ox + cos_r * oy).reshape(shape))
        bin_step = [int(round(d * np.sign(curv))) for curv, d in prims]
        return prims, thetas, rel, cent_x, cent_y, bin_step

    def _search(self) -> list[Piece]:
        c, p = self.ctx, self.inp.params
        step = c.step
        prims, thetas, rel, cent_x, cent_y, bin_step = self._primitives()
        st = c.static
        # Searching backward in time, a forward primitive is driven in reverse.
        real_reverse = np.array([(d < 0) != self.backward for _, d in prims])
        prim_cost = np.array([step * (p.reverse_penalty if reverse else 1.0) + (_STEER_COST * step if curv else 0.0)
                              for (curv, _), reverse in zip(prims, real_reverse)])
        sc = np.empty(lattice_search.N_SCALARS)
        sc[lattice_search.F_NEAR_COST] = p.clearance_cost * step
        sc[lattice_search.F_TURN_PENALTY] = p.direction_change_penalty_m
        sc[lattice_search.F_STEER_STEP] = _STEER_COST * step
        sc[lattice_search.F_REVERSE_EXTRA] = p.reverse_penalty - 1.0
        sc[lattice_search.F_H_WEIGHT] = _H_WEIGHT
        sc[lattice_search.F_RS_REACH] = _RS_HEURISTIC_RADII * c.radius
        # A word is never shorter than the straight line to the goal: beyond this no attempt can succeed.
        sc[lattice_search.F_ANALYTIC_REACH] = _ANALYTIC_MAX_RADII * c.radius + 1e-6
        sc[lattice_search.F_ANALYTIC_SPACING] = _ANALYTIC_SPACING * step
        sc[lattice_search.F_ANALYTIC_MAX_INTERVAL] = _ANALYTIC_MAX_INTERVAL
        sc[lattice_search.F_GOAL_X], sc[lattice_search.F_GOAL_Y] = self.goal[0], self.goal[1]
        sc[lattice_search.F_GOAL_COS], sc[lattice_search.F_GOAL_SIN] = math.cos(self.goal[2]), math.sin(self.goal[2])
        sc[lattice_search.F_RADIUS] = c.radius
        sc[lattice_search.F_KEY_CELL] = c.coarse_cell
        sc[lattice_search.F_H_CELL], sc[lattice_search.F_H_WEST] = c.coarse_cell, c.coarse_west
        sc[lattice_search.F_H_NORTH] = c.coarse_north
        sc[lattice_search.F_WEST], sc[lattice_search.F_NORTH], sc[lattice_search.F_RES] = \
            st.west_x, st.north_y, st.resolution_m
        theta_list = thetas.tolist()
        cos_t = np.array([math.cos(t) for t in theta_list])  # the heuristic's headings, as math.cos gives them
        sin_t = np.array([math.sin(t) for t in theta_list])
        search = lattice_search.Search(n_nodes=1 + len(prims) * (self.cap + 1))
        search.start(self.start[0], self.start[1], 0)
        args = (sc, c.proximity, cent_x, cent_y, np.ascontiguousarray(rel[:, :, 0]),
                np.ascontiguousarray(rel[:, :, 1]), np.ascontiguousarray(self.avoid),
                np.ascontiguousarray(rel[:, :, 0, -1]), np.ascontiguousarray(rel[:, :, 1, -1]),
                np.array(bin_step, dtype=np.int64), np.array([curv for curv, _ in prims]),
                np.array([d for _, d in prims], dtype=np.int64), prim_cost, real_reverse, cos_t, sin_t,
                np.ascontiguousarray(self.h_grid), self.cap, self.inp.clock is not None)
        while True:
            code = search.run(*args)
            if code == lattice_search.ANALYTIC:
                node = search.node
                tail = self._analytic((float(search.xs[node]), float(search.ys[node]),
                                       float(thetas[search.bins[node]])))
                if tail is not None:
                    self.stats["expanded_nodes"] += search.expanded
                    self.stats["analytic_attempts"] += int(search.state[lattice_search.S_SKIPPED])
                    return self._chain(search, node, prims, thetas) + tail
            elif code == lattice_search.TIME:
                if self._out_of_time():
                    self._give_up(search, f"the time budget ({p.time_budget_s:g} s) ran out")
            elif code == lattice_search.CAP:
                what = "max_expansions" if self.cap == p.max_expansions else "half of max_expansions"
                self._give_up(search, f"{what}={p.max_expansions} reached")
            else:
                self._give_up(search, "every pose reachable from the start was searched", unreachable=True)

    def _out_of_time(self) -> bool:
        return self.inp.clock is not None and self.inp.clock() > self.deadline

    def _give_up(self, search: lattice_search.Search, why: str, unreachable: bool = False):
        self.stats["analytic_attempts"] += int(search.state[lattice_search.S_SKIPPED])
        self._refuse(search.expanded, why, unreachable)

    def _refuse(self, expanded: int, why: str, unreachable: bool = False):
        """Raise the PlanError that names the goal, why the search stopped and how far it got."""
        self.stats["expanded_nodes"] += expanded
        g = self.real_goal
        what = "is unreachable" if unreachable else "was not reached"
        err = PlanError(f"{self.goal_name} ({g[0]:.2f}, {g[1]:.2f}, psi {g[2]:.2f}) {what}: {why} "
                        f"({expanded} nodes expanded)")
        err.stats = dict(self.stats)
        raise err

    def _analytic(self, pose) -> list[Piece] | None:
        """The cheapest clear one (costed as the search costs) of the shortest few words to the goal."""
        self.stats["analytic_attempts"] += 1
        best, best_cost = None, math.inf
        for pieces in reeds_shepp.connections(pose, self.goal, self.ctx.radius,
                                              forward_only=not self.ctx.can_reverse, limit=_ANALYTIC_WORDS):
            if total_length(pieces) > _ANALYTIC_MAX_RADII * self.ctx.radius:
                break  # shortest first: the rest are longer still
            if _has_stub(pieces, self.ctx.step):
                continue
            cost = self.pieces_cost(pieces)
            if cost < best_cost:
                best, best_cost = pieces, cost
        return best

    def _chain(self, search: lattice_search.Search, node: int, prims, thetas) -> list[Piece]:
        out = []
        parents, bins = search.parents, search.bins
        while parents[node] >= 0:
            par = int(parents[node])
            out.append(Piece(float(search.xs[par]), float(search.ys[par]), float(thetas[bins[par]]), self.ctx.step,
                             float(search.curvs[node]), int(search.dirs[node])))
            node = par
        return out[::-1]

    # -- smoothing ---------------------------------------------------------------------------------
    def smooth(self, pieces: list[Piece]) -> list[Piece]:
        """Shortcut runs of one direction with shorter clear single-direction Reeds-Shepp words."""
        out: list[Piece] = []
        i = 0
        while i < len(pieces):
            j = i
            while j + 1 < len(pieces) and pieces[j + 1].direction == pieces[i].direction:
                j += 1
            out += self._shortcut(pieces[i:j + 1])
            i = j + 1
        return out

    def _shortcut(self, run: list[Piece]) -> list[Piece]:
        d = run[0].direction
        poses = [(p.x, p.y, p.psi) for p in run] + [run[-1].end()]
        costs = [self.pieces_cost([q]) for q in run]
        out: list[Piece] = []
        i, n = 0, len(run)
        while i < n:
            replaced = False
            gap = n - i
            while gap >= 2 and not self._out_of_time():
                j = i + gap
                original = sum(costs[i:j])
                for cand in reeds_shepp.connections(poses[i], poses[j], self.ctx.radius, limit=3):
                    if all(p.direction == d for p in cand) and self.pieces_cost(cand) < original - 1e-6:
                        out += cand
                        i, replaced = j, True
                        break
                if replaced:
                    break
                gap //= 2
            if not replaced:
                out.append(run[i])
                i += 1
        return out


