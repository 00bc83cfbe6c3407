"""The hybrid A* expansion loop in plain Python (the test oracle of the compiled one).

This is the loop services/global_planner/strategies/hybrid_astar.py ran before the loop moved into
lattice_search.py's kernel: heapq, a dict of best costs and a set of closed cells, the lookups through
grid_search.rows_worst_at, the heuristic as a closure with reeds_shepp.words. `PythonLeg` is the strategy's
`_Leg` with only `_search` replaced, so the same checks, analytic expansion and smoothing run around it.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from services.global_planner.strategies import reeds_shepp
from services.global_planner.strategies.grid_search import rows_worst_at
from services.global_planner.strategies.hybrid_astar import (_ANALYTIC_MAX_INTERVAL, _ANALYTIC_SPACING, _H_WEIGHT,
                                                              _RS_HEURISTIC_RADII, _STEER_COST, _Leg)
from services.global_planner.strategies.pieces import Piece


class PythonLeg(_Leg):
    def _search(self) -> list[Piece]:
        c, p = self.ctx, self.inp.params
        step = c.step
        prims, thetas, rel, cent_x, cent_y, bin_step = self._primitives()
        end_dx, end_dy = rel[:, :, 0, -1].tolist(), rel[:, :, 1, -1].tolist()  # python floats: a faster loop
        proximity, st = c.proximity, c.static
        near_cost = p.clearance_cost * step
        h_grid, h_rows, h_cols = self.h_grid, self.h_grid.shape[0], self.h_grid.shape[1]
        gx, gy, hc, hw, hn_ = self.goal[0], self.goal[1], c.coarse_cell, c.coarse_west, c.coarse_north

        gpsi, radius = self.goal[2], c.radius
        cg, sg = math.cos(gpsi), math.sin(gpsi)

        def h(px, py, ptheta):
            row = min(max(int((hn_ - py) // hc), 0), h_rows - 1)
            col = min(max(int((px - hw) // hc), 0), h_cols - 1)
            grid = h_grid[row, col]
            if grid > _RS_HEURISTIC_RADII * radius:
                return max(grid, math.hypot(gx - px, gy - py))
            # Near the goal the heading matters: the obstacle-free Reeds-Shepp length (a turnaround costs).
            dx, dy = (px - gx) / radius, (py - gy) / radius  # the node seen from the goal, mirrored below
            cn, sn = math.cos(ptheta), math.sin(ptheta)
            lx, ly = -(cn * dx + sn * dy), -(-sn * dx + cn * dy)
            ws = reeds_shepp.words(lx, ly, math.atan2(sg * cn - cg * sn, cg * cn + sg * sn))
            rs_len = ws[0].length * radius if ws else 0.0
            return max(grid, rs_len)

        # Searching backward in time, a forward primitive is driven in reverse.
        prim_cost = [step * (p.reverse_penalty if (d < 0) != self.backward else 1.0)
                     + (_STEER_COST * step if curv else 0.0)
                     for curv, d in prims]
        real_reverse = [(d < 0) != self.backward for _, d in prims]
        xs, ys, bins, dirs, curvs, parents = [self.start[0]], [self.start[1]], [0], [0], [0.0], [-1]
        g_of = [0.0]
        cell = c.coarse_cell
        best: dict[tuple[int, int, int], float] = {}
        closed: set[tuple[int, int, int]] = set()
        heap = [(0.0, 0, 0)]
        counter = 1
        expanded = 0
        while heap:
            _, _, node = heapq.heappop(heap)
            x, y, b = xs[node], ys[node], bins[node]
            key = (int(math.floor(x / cell)), int(math.floor(y / cell)), b)
            if key in closed:
                continue
            closed.add(key)
            expanded += 1
            if expanded % 64 == 0 and self._out_of_time():
                self._refuse(expanded, f"the time budget ({p.time_budget_s:g} s) ran out")
            if expanded > self.cap:
                what = "max_expansions" if self.cap == p.max_expansions else "half of max_expansions"
                self._refuse(expanded, f"{what}={p.max_expansions} reached")
            hx = h(x, y, float(thetas[b]))
            interval = min(max(int(hx / (_ANALYTIC_SPACING * step)), 1), _ANALYTIC_MAX_INTERVAL)
            if expanded % interval == 0:
                tail = self._analytic((x, y, float(thetas[b])))
                if tail is not None:
                    self.stats["expanded_nodes"] += expanded
                    return self._python_chain(node, xs, ys, bins, dirs, curvs, parents, thetas) + tail
            near = rows_worst_at(proximity, st.west_x, st.north_y, st.resolution_m, x, y, cent_x[b], cent_y[b])
            ok = near < math.inf
            if len(self.avoid):
                ok &= self._axle_clear(x + rel[b, :, 0], y + rel[b, :, 1]).all(axis=1)
            for j in np.flatnonzero(ok).tolist():
                curv, d = prims[j]
                nx, ny = x + end_dx[b][j], y + end_dy[b][j]
                nb = (b + bin_step[j]) % c.n_bins
                nkey = (int(math.floor(nx / cell)), int(math.floor(ny / cell)), nb)
                if nkey in closed:
                    continue
                g = g_of[node] + prim_cost[j] + near_cost * near[j]
                if dirs[node] != 0 and dirs[node] != d:
                    g += p.direction_change_penalty_m
                if curvs[node] != curv and dirs[node] != 0:
                    g += _STEER_COST * step
                if g >= best.get(nkey, math.inf):
                    continue
                hn = h(nx, ny, float(thetas[nb]))
                if hn == math.inf:
                    continue
                f = g + _H_WEIGHT * hn
                if real_reverse[j]:
                    # Reversing on: all the way costs reverse_penalty per metre, else a cusp and forward.
                    f += min(hn * (p.reverse_penalty - 1.0), p.direction_change_penalty_m)
                best[nkey] = g
                xs.append(nx)
                ys.append(ny)
                bins.append(nb)
                dirs.append(d)
                curvs.append(curv)
                parents.append(node)
                g_of.append(g)
                heapq.heappush(heap, (f, counter, len(xs) - 1))
                counter += 1
        self._refuse(expanded, "every pose reachable from the start was searched", unreachable=True)


    def _python_chain(self, node, xs, ys, bins, dirs, curvs, parents, thetas) -> list[Piece]:
        out = []
        while parents[node] >= 0:
            par = parents[node]
            out.append(Piece(xs[par], ys[par], float(thetas[bins[par]]), self.ctx.step, curvs[node], dirs[node]))
            node = par
        return out[::-1]
