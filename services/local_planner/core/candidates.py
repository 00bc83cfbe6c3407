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
