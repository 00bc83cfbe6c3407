"""Stage 5: candidate steering rates (paper IV-B, IV-C); the rollout itself is
`kernels.rollout_candidates`.

Cubic shaping reading: the paper's map u^3 / max(|u|, eps) is applied to the
sample normalised by u_max and scaled back, delta_dot = u_max * n^3/max(|n|, eps)
with n = u / u_max. For u_max = 1 rad/s both are the same; for the usual
u_max < 1 the literal form would cap the steering rate at u_max^2 (and is
not a rate dimensionally), losing the extremes the paper says are kept.
"""

from __future__ import annotations

import functools

import numpy as np


def steering_rate_bound(speed: float, v_max: float, u0: float, d_eff: float, u_min: float, taper_m: float) -> float:
    """u_max = min(u0 (1 - |v|/v_max), clamp(u0 d_eff / taper, u_min, u0)) [rad/s]."""
    u_speed = max(0.0, u0 * (1.0 - abs(speed) / v_max))
    u_prox = min(max(u0 * d_eff / taper_m, u_min), u0)
    return min(u_speed, u_prox)


@functools.lru_cache(maxsize=16)
def shaping_grid(n_candidates: int, eps: float) -> np.ndarray:
    """n^3 / max(|n|, eps) on N_c uniform samples n of [-1, 1] (fixed per parameter set)."""
    n = np.linspace(-1.0, 1.0, n_candidates)
    grid = n**3 / np.maximum(np.abs(n), eps)
    grid.flags.writeable = False
    return grid


def shaped_rates(u_max: float, n_candidates: int, eps: float) -> np.ndarray:
    """N_c uniform samples of [-u_max, u_max] through the cubic shaping."""
    if n_candidates == 1 or u_max == 0.0:
        return np.zeros(n_candidates)
    return u_max * shaping_grid(n_candidates, eps)


def return_rate_bound(u_max: float, u_rest: float, delta0: float, dt: float) -> float:
    """The bound on the side of the fan that steers back toward straight [rad/s] (docs/paper-readings.md,
    Stage 5: the fan's return side): the bound at rest (`steering_rate_bound` at v = 0: the actuator and the
    proximity taper, not the speed taper), but no more than reaches straight within one step, and never
    below u_max."""
    return max(u_max, min(u_rest, abs(delta0) / dt))


def candidate_rates(u_max: float, u_return: float, delta0: float, n_candidates: int, eps: float) -> np.ndarray:
    """The shaped fan with the side that reduces |delta0| scaled by u_return instead of u_max (ascending)."""
    if n_candidates == 1 or (u_max == 0.0 and u_return == 0.0):
        return np.zeros(n_candidates)
    grid = shaping_grid(n_candidates, eps)
    lo = u_return if delta0 > 0.0 else u_max  # negative rates reduce a positive angle
    hi = u_return if delta0 < 0.0 else u_max
    return np.where(grid < 0.0, lo * grid, hi * grid)
