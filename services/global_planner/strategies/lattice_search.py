"""The hybrid A* expansion loop as one compiled kernel (numba, cached on disk), and the heuristic's
Reeds-Shepp length.

`expand` runs the search of hybrid_astar.py's `_Leg` (its module docstring has the rules: primitives,
costs, duplicate cells, heuristic) on arrays: the nodes, a binary heap ordered by (f, push counter) and an
open-addressing table of the duplicate cells (best cost so far, closed). It pauses, returning a code with
its whole state in the arrays, where Python has work to do:

- `ANALYTIC`: an analytic expansion is due at the popped node and the goal is within the words' reach
  (reeds_shepp.py stays in Python); `expand` is called again to go on when no word is taken. An attempt
  due further from the goal than `_ANALYTIC_MAX_RADII` turning radii (plus a micrometre) is only counted:
  a word is never shorter than the straight line, so every word would have been longer than the limit;
- `TIME`: every 64 expansions when the search has a clock (the kernel never reads one);
- `CAP`: max_expansions spent; `EXHAUSTED`: every reachable pose searched.

The heap's order is a total order (each push has its own counter), so the pops are the ones heapq gave.
Distances are sqrt(dx * dx + dy * dy): Python's math.hypot rounds differently from libm's in the last
bit, which only a tie between two nodes' f could show.
"""

from __future__ import annotations

import math

import numba
import numpy as np

ANALYTIC, TIME, CAP, EXHAUSTED = 1, 2, 3, 4

# state (int64) slots
S_EXPANDED, S_COUNTER, S_NODES, S_HEAP, S_PHASE, S_NODE, S_SKIPPED = range(7)
N_STATE = 7
# scalars (float64) slots
(F_NEAR_COST, F_TURN_PENALTY, F_STEER_STEP, F_REVERSE_EXTRA, F_H_WEIGHT, F_RS_REACH, F_ANALYTIC_REACH,
 F_ANALYTIC_SPACING, F_GOAL_X, F_GOAL_Y, F_GOAL_COS, F_GOAL_SIN, F_RADIUS, F_KEY_CELL, F_H_CELL, F_H_WEST,
 F_H_NORTH, F_WEST, F_NORTH, F_RES, F_ANALYTIC_MAX_INTERVAL) = range(21)
N_SCALARS = 21

_ZERO = 1e-10
_EDGE = 1e-9  # in cells: far beyond the few ulps a product and a quotient differ by (rasters < 10^6 cells)
_KEY_OFFSET = 1 << 20  # duplicate-cell indices within +-2^20 cells


@numba.njit(cache=True, nogil=True)
def _mod2pi(a):  # pragma: no cover - compiled
    v = np.fmod(a, 2 * math.pi)  # exact, as math.fmod
    if v < -math.pi:
        v += 2 * math.pi
    elif v > math.pi:
        v -= 2 * math.pi
    return v


@numba.njit(cache=True, nogil=True)
def _sum3(a, b, c, backwards):  # pragma: no cover - compiled
    # A word's length sums its segments in the word's order (reeds_shepp.Word.length).
    if backwards:
        return abs(c) + abs(b) + abs(a)
    return abs(a) + abs(b) + abs(c)


@numba.njit(cache=True, nogil=True)
def _family(k, x, y, phi, backwards):  # pragma: no cover - compiled
    """The length of reeds_shepp.py's family k (0 LSL, 1 LSR, 2 LRL, 3 LRSL, 4 LRSR) to (x, y, phi); inf: none."""
    if k == 0:
        a, b = x - math.sin(phi), y - 1.0 + math.cos(phi)
        u, t = math.sqrt(a * a + b * b), math.atan2(b, a)
        if t >= -_ZERO:
            v = _mod2pi(phi - t)
            if v >= -_ZERO:
                return _sum3(t, u, v, backwards)
    elif k == 1:
        a, b = x + math.sin(phi), y - 1.0 - math.cos(phi)
        u1, t1 = math.sqrt(a * a + b * b), math.atan2(b, a)
        u1 = u1 * u1
        if u1 >= 4.0:
            u = math.sqrt(u1 - 4.0)
            theta = math.atan2(2.0, u)
            t = _mod2pi(t1 + theta)
            v = _mod2pi(t - phi)
            if t >= -_ZERO and v >= -_ZERO:
                return _sum3(t, u, v, backwards)
    elif k == 2:
        a, b = x - math.sin(phi), y - 1.0 + math.cos(phi)
        u1, theta = math.sqrt(a * a + b * b), math.atan2(b, a)
        if u1 <= 4.0:
            u = -2.0 * math.asin(0.25 * u1)
            t = _mod2pi(theta + 0.5 * u + math.pi)
            v = _mod2pi(phi - t + u)
            if t >= -_ZERO and u <= _ZERO:
                return _sum3(t, u, v, backwards)
    elif k == 3:
        a, b = x - math.sin(phi), y - 1.0 + math.cos(phi)
        rho, theta = math.sqrt(a * a + b * b), math.atan2(b, a)
        if rho >= 2.0:
            r = math.sqrt(rho * rho - 4.0)
            u = 2.0 - r
            t = _mod2pi(theta + math.atan2(r, -2.0))
            v = _mod2pi(phi - math.pi / 2 - t)
            if t >= -_ZERO and u <= _ZERO and v <= _ZERO:
                return _sum4(t, -math.pi / 2, u, v, backwards)
    else:
        a, b = -(y - 1.0 - math.cos(phi)), x + math.sin(phi)
        rho, theta = math.sqrt(a * a + b * b), math.atan2(b, a)
        if rho >= 2.0:
            t = theta
            u = 2.0 - rho
            v = _mod2pi(t + math.pi / 2 - phi)
            if t >= -_ZERO and u <= _ZERO and v <= _ZERO:
                return _sum4(t, -math.pi / 2, u, v, backwards)
    return np.inf


@numba.njit(cache=True, nogil=True)
def _sum4(a, b, c, d, backwards):  # pragma: no cover - compiled
    if backwards:
        return abs(d) + abs(c) + abs(b) + abs(a)
    return abs(a) + abs(b) + abs(c) + abs(d)


@numba.njit(cache=True, nogil=True)
def rs_length(x, y, phi):  # pragma: no cover - compiled
    """The shortest word of reeds_shepp.words(x, y, phi) (normalised length); 0.0 when there is none."""
    best = np.inf
    xb = x * math.cos(phi) + y * math.sin(phi)
    yb = x * math.sin(phi) - y * math.cos(phi)
    for k, backwards in ((0, False), (1, False), (2, False), (2, True), (3, False), (4, False), (3, True),
                         (4, True)):
        gx, gy = (xb, yb) if backwards else (x, y)
        for sx, sy, sphi in ((1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (1.0, -1.0, -1.0), (-1.0, -1.0, 1.0)):
            length = _family(k, sx * gx, sy * gy, sphi * phi, backwards)
            if length < best:
                best = length
    return best if best < np.inf else 0.0


@numba.njit(cache=True, nogil=True)
def _h(sc, h_grid, cos_t, sin_t, px, py, b):  # pragma: no cover - compiled
    """hybrid_astar's heuristic at the rear-axle point (px, py) heading bin b (unweighted)."""
    rows, cols = h_grid.shape
    row = min(max(int((sc[F_H_NORTH] - py) // sc[F_H_CELL]), 0), rows - 1)
    col = min(max(int((px - sc[F_H_WEST]) // sc[F_H_CELL]), 0), cols - 1)
    grid = h_grid[row, col]
    gx, gy = sc[F_GOAL_X], sc[F_GOAL_Y]
    if grid > sc[F_RS_REACH]:
        ex, ey = gx - px, gy - py
        return max(grid, math.sqrt(ex * ex + ey * ey))
    radius = sc[F_RADIUS]
    dx, dy = (px - gx) / radius, (py - gy) / radius  # the node seen from the goal
    cn, sn = cos_t[b], sin_t[b]
    cg, sg = sc[F_GOAL_COS], sc[F_GOAL_SIN]
    lx, ly = -(cn * dx + sn * dy), -(-sn * dx + cn * dy)
    rs_len = rs_length(lx, ly, math.atan2(sg * cn - cg * sn, cg * cn + sg * sn)) * radius
    return max(grid, rs_len)


@numba.njit(cache=True, nogil=True)
def _slot(tab_key, key):  # pragma: no cover - compiled
    """Where key is in the open-addressing table, else the empty slot it goes in."""
    mask = tab_key.shape[0] - 1
    i = ((key * 2654435761) >> 13) & mask
    while tab_key[i] != key and tab_key[i] != -1:
        i = (i + 1) & mask
    return i


@numba.njit(cache=True, nogil=True)
def _key(sc, x, y, b):  # pragma: no cover - compiled
    cell = sc[F_KEY_CELL]
    kx = np.int64(math.floor(x / cell)) + _KEY_OFFSET
    ky = np.int64(math.floor(y / cell)) + _KEY_OFFSET
    return ((kx << 21) | ky) << 7 | b


@numba.njit(cache=True, nogil=True)
def _cells(a, res, inv_res):  # pragma: no cover - compiled
    """floor(a / res), as grid_search's lookups compute it, at the cost of a product: the quotient rounded
    differently can only cross an integer when the product lies within a few ulps of one."""
    t = a * inv_res
    k = math.floor(t)
    if _EDGE < t - k < 1.0 - _EDGE:
        return k
    return math.floor(a / res)


@numba.njit(cache=True, nogil=True)
def _added(g, extra):  # pragma: no cover - compiled
    # g + 0.0 is g; a penalty is added as the Python search added it (only when it applies)
    return g + extra if extra != 0.0 else g


@numba.njit(cache=True, nogil=True)
def _before(f_a, c_a, f_b, c_b):  # pragma: no cover - compiled
    return f_a < f_b or (f_a == f_b and c_a < c_b)


@numba.njit(cache=True, nogil=True)
def _push(heap_f, heap_c, heap_n, n, f, c, node):  # pragma: no cover - compiled
    i = n
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(f, c, heap_f[parent], heap_c[parent]):
            break
        heap_f[i], heap_c[i], heap_n[i] = heap_f[parent], heap_c[parent], heap_n[parent]
        i = parent
    heap_f[i], heap_c[i], heap_n[i] = f, c, node


@numba.njit(cache=True, nogil=True)
def _pop(heap_f, heap_c, heap_n, n):  # pragma: no cover - compiled
    """The first node of the heap of n entries (then n - 1 entries)."""
    top = heap_n[0]
    n -= 1
    f, c, node = heap_f[n], heap_c[n], heap_n[n]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= n:
            break
        if child + 1 < n and _before(heap_f[child + 1], heap_c[child + 1], heap_f[child], heap_c[child]):
            child += 1
        if not _before(heap_f[child], heap_c[child], f, c):
            break
        heap_f[i], heap_c[i], heap_n[i] = heap_f[child], heap_c[child], heap_n[child]
        i = child
    if n > 0:
        heap_f[i], heap_c[i], heap_n[i] = f, c, node
    return top


@numba.njit(cache=True, nogil=True)
def expand(state, sc, heap_f, heap_c, heap_n, xs, ys, bins, dirs, curvs, g_of, parents, tab_key, tab_g,
           tab_closed, proximity, cent_x, cent_y, rel_x, rel_y, avoid, end_dx, end_dy, bin_step, prim_curv,
           prim_dir, prim_cost, real_reverse, cos_t, sin_t, h_grid, cap, timed):  # pragma: no cover - compiled
    """Run the search from its state until a pause (the codes above); the popped node is state[S_NODE]."""
    n_bins, n_prims, n_points = cent_x.shape
    n_samples = rel_x.shape[2]
    rows, cols = proximity.shape
    west, north, res = sc[F_WEST], sc[F_NORTH], sc[F_RES]
    inv_res = 1.0 / res
    phase, node = state[S_PHASE], state[S_NODE]
    while True:
        if phase == 0:
            if state[S_HEAP] == 0:
                return EXHAUSTED
            node = _pop(heap_f, heap_c, heap_n, state[S_HEAP])
            state[S_HEAP] -= 1
            slot = _slot(tab_key, _key(sc, xs[node], ys[node], bins[node]))
            if tab_key[slot] != -1 and tab_closed[slot]:
                continue
            if tab_key[slot] == -1:
                tab_key[slot] = _key(sc, xs[node], ys[node], bins[node])
                tab_g[slot] = np.inf
            tab_closed[slot] = 1
            state[S_EXPANDED] += 1
            phase = 1
            if timed and state[S_EXPANDED] % 64 == 0:
                state[S_PHASE], state[S_NODE] = phase, node
                return TIME
        x, y, b = xs[node], ys[node], bins[node]
        if phase == 1:
            if state[S_EXPANDED] > cap:
                state[S_PHASE], state[S_NODE] = phase, node
                return CAP
            hx = _h(sc, h_grid, cos_t, sin_t, x, y, b)
            interval = min(max(int(hx / sc[F_ANALYTIC_SPACING]), 1), int(sc[F_ANALYTIC_MAX_INTERVAL]))
            phase = 2
            if state[S_EXPANDED] % interval == 0:
                ex, ey = sc[F_GOAL_X] - x, sc[F_GOAL_Y] - y
                if math.sqrt(ex * ex + ey * ey) <= sc[F_ANALYTIC_REACH]:
                    state[S_PHASE], state[S_NODE] = phase, node
                    return ANALYTIC
                state[S_SKIPPED] += 1
        # phase 2: the node's children. A child whose cell is closed, or whose cost without the proximity
        # term (>= 0) already matches the cell's best, is dropped before its lookups: dropped all the same.
        for j in range(n_prims):
            nx, ny = x + end_dx[b, j], y + end_dy[b, j]
            nb = (b + bin_step[j]) % n_bins
            nkey = _key(sc, nx, ny, nb)
            slot = _slot(tab_key, nkey)
            known = tab_key[slot] == nkey
            if known and tab_closed[slot]:
                continue
            best = tab_g[slot] if known else np.inf
            turn = 0.0
            if dirs[node] != 0 and dirs[node] != prim_dir[j]:
                turn += sc[F_TURN_PENALTY]
            steer = curvs[node] != prim_curv[j] and dirs[node] != 0
            base = g_of[node] + prim_cost[j]
            if _added(_added(base, turn), sc[F_STEER_STEP] if steer else 0.0) >= best:
                continue
            near = 0.0
            for m in range(n_points):
                c = _cells(x + cent_x[b, j, m] - west, res, inv_res)
                r = _cells(north - y - cent_y[b, j, m], res, inv_res)
                if r < 0 or r >= rows or c < 0 or c >= cols:
                    near = np.inf
                    break
                v = proximity[r, c]
                if v > near:
                    near = v
                    if v == np.inf:
                        break
            if near == np.inf:
                continue
            clear = True
            for a in range(avoid.shape[0]):
                ax, ay, ar = avoid[a, 0], avoid[a, 1], avoid[a, 2]
                for s in range(n_samples):
                    px, py = x + rel_x[b, j, s], y + rel_y[b, j, s]
                    if (px - ax) ** 2 + (py - ay) ** 2 < ar * ar:
                        clear = False
                        break
                if not clear:
                    break
            if not clear:
                continue
            g = base + sc[F_NEAR_COST] * near
            if turn != 0.0:
                g += turn
            if steer:
                g += sc[F_STEER_STEP]
            if g >= best:
                continue
            hn = _h(sc, h_grid, cos_t, sin_t, nx, ny, nb)
            if hn == np.inf:
                continue
            f = g + sc[F_H_WEIGHT] * hn
            if real_reverse[j]:
                f += min(hn * sc[F_REVERSE_EXTRA], sc[F_TURN_PENALTY])
            if not known:
                tab_key[slot] = nkey
                tab_closed[slot] = 0
            tab_g[slot] = g
            i = state[S_NODES]
            xs[i], ys[i], bins[i], g_of[i], parents[i] = nx, ny, nb, g, node
            dirs[i], curvs[i] = prim_dir[j], prim_curv[j]
            state[S_NODES] += 1
            _push(heap_f, heap_c, heap_n, state[S_HEAP], f, state[S_COUNTER], i)
            state[S_HEAP] += 1
            state[S_COUNTER] += 1
        phase = 0


def warm_up() -> None:
    """Compile (or load from the disk cache) the kernel at start, so no plan pays for it."""
    rs_length(1.0, 0.5, 0.3)
    search = Search(n_nodes=8)
    proximity = np.zeros((4, 4))
    shape3 = (1, 1, 1)
    sc = np.ones(N_SCALARS)
    sc[F_WEST], sc[F_NORTH], sc[F_H_WEST], sc[F_H_NORTH] = -2.0, 2.0, -2.0, 2.0
    search.start(0.5, -0.5, 0)
    search.run(sc, proximity, np.zeros(shape3), np.zeros(shape3), np.zeros(shape3),
               np.zeros(shape3), np.zeros((0, 3)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros(1, np.int64),
               np.zeros(1), np.ones(1, np.int64), np.ones(1), np.zeros(1, np.bool_), np.ones(1), np.zeros(1),
               np.zeros((4, 4)), 1, False)


class Search:
    """The arrays of one search (nodes, heap, duplicate table) and its state between pauses."""

    def __init__(self, n_nodes: int) -> None:
        """`n_nodes`: room for every node the search may push (1 + primitives x (its cap + 1))."""
        self.state = np.zeros(N_STATE, np.int64)
        self.heap_f, self.heap_c, self.heap_n = np.empty(n_nodes), np.empty(n_nodes, np.int64), \
            np.empty(n_nodes, np.int64)
        self.xs, self.ys, self.g_of, self.curvs = (np.empty(n_nodes) for _ in range(4))
        self.bins, self.dirs, self.parents = (np.empty(n_nodes, np.int64) for _ in range(3))
        size = 1 << max(int(2 * n_nodes).bit_length(), 4)
        self.tab_key = np.full(size, -1, np.int64)
        self.tab_g = np.empty(size)
        self.tab_closed = np.zeros(size, np.uint8)

    def start(self, x: float, y: float, heading_bin: int) -> None:
        """The root node (bin 0, no direction), pushed with f 0."""
        self.xs[0], self.ys[0], self.bins[0], self.dirs[0], self.curvs[0], self.g_of[0], self.parents[0] = \
            x, y, heading_bin, 0, 0.0, 0.0, -1
        self.heap_f[0], self.heap_c[0], self.heap_n[0] = 0.0, 0, 0
        self.state[S_NODES], self.state[S_HEAP], self.state[S_COUNTER] = 1, 1, 1

    def run(self, sc, proximity, cent_x, cent_y, rel_x, rel_y, avoid, end_dx, end_dy, bin_step, prim_curv,
            prim_dir, prim_cost, real_reverse, cos_t, sin_t, h_grid, cap: int, timed: bool) -> int:
        return expand(self.state, sc, self.heap_f, self.heap_c, self.heap_n, self.xs, self.ys, self.bins,
                      self.dirs, self.curvs, self.g_of, self.parents, self.tab_key, self.tab_g, self.tab_closed,
                      proximity, cent_x, cent_y, rel_x, rel_y, avoid, end_dx, end_dy, bin_step, prim_curv,
                      prim_dir, prim_cost, real_reverse, cos_t, sin_t, h_grid, cap, timed)

    @property
    def expanded(self) -> int:
        return int(self.state[S_EXPANDED])

    @property
    def node(self) -> int:
        return int(self.state[S_NODE])
