"""Stage 6: the four cost terms, sigmoid distance-adaptive weights, the choice (paper VII).

The footprint sweep and C_obs are `kernels.sweep_candidates`; this module
turns per-candidate results into costs, per candidate in compiled code
(`route_kernels.candidate_costs`):

    C_goal    = 1 - exp(-|p_end - g|^2 / (2 L^2))
    C_heading = 1 - exp(-wrap(psi_end - psi_g)^2 / (2 pi^2))     wrapped to [-pi, pi] first
    C_path    = 1 - exp(-1/2 (20 e_mean / L)^2),  e_mean = Sigma_e / (number of points compared)
    C_obs     = clip(C_obs, 0, 1)

Reading of C_path: the paper's prose says "a mean per-step deviation of 5% of
L maps to unit normalized cost", which is 20 e_mean / L = 1; its typeset
20 Sigma_e / L with the plain sum saturates C_path at ~1 for every candidate
once the mean deviation passes L / (20 N) (2 mm for the paper's case), so path
fidelity would stop discriminating.

Terms are kept separately for the status message (each term's share, as
Nav2's critics report theirs).
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from services.local_planner.core import route_kernels


def sigmoid_scale(d_eff: float, d_threshold: float) -> float:
    """sigma(rho) = 1 / (1 + e^(2(rho - 1))), rho = d_eff / d_threshold."""
    z = 2.0 * (d_eff / d_threshold - 1.0)
    if z > 700.0:  # exp overflow: sigma is 0 to double precision
        return 0.0
    return 1.0 / (1.0 + math.exp(z))


class Costs(msgspec.Struct, frozen=True):
    goal: np.ndarray
    heading: np.ndarray
    path: np.ndarray
    obs: np.ndarray
    total: np.ndarray  # +inf where infeasible
    feasible: np.ndarray  # bool
    sigma: float
    w_goal: float  # adapted weights w_g*, w_h*
    w_heading: float
    chosen: int  # -1 when none is feasible


def evaluate_costs(
    end_x, end_y, end_psi, sum_e, n_points: int, c_obs, feasible, goal_x: float, goal_y: float, goal_psi: float,
    lookahead_m: float, d_eff: float, d_threshold: float, w_g: float, w_h: float, w_p: float, w_obs: float,
) -> Costs:
    """The four terms per candidate (the module's formulas), the adapted weights w_g* = w_g (1 + 2 sigma),
    w_h* = w_h (1 + 2 sigma), the total (+inf where infeasible) and the choice: the lowest total, ties to the
    lowest index."""
    sigma = sigmoid_scale(d_eff, d_threshold)
    wg = w_g * (1.0 + 2.0 * sigma)
    wh = w_h * (1.0 + 2.0 * sigma)
    c = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731 - the end points are column views
    feasible = np.ascontiguousarray(feasible, dtype=np.bool_)
    cg, ch, cp, co, total = np.empty((5, feasible.shape[0]))  # fresh each cycle: the diagnostics keep them
    chosen = route_kernels.candidate_costs(c(end_x), c(end_y), c(end_psi), c(sum_e), int(n_points), c(c_obs), feasible,
                                           float(goal_x), float(goal_y), float(goal_psi), float(lookahead_m),
                                           float(wg), float(wh), float(w_p), float(w_obs), cg, ch, cp, co, total)
    return Costs(cg, ch, cp, co, total, feasible, sigma, wg, wh, chosen)
