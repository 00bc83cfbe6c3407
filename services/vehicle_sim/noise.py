"""Localization and perception noise from the scenario's `[noise]` table.

Localization = truth + a slowly drifting position bias + white noise.
The bias is a first-order Gauss-Markov process per axis with time constant
`bias_tau_s` and stationary standard deviation `bias_xy_m / sqrt(2)`, so its
RMS magnitude is `bias_xy_m` (the GNSS profile's 1-3 m class error); it starts
from its stationary distribution. Steering angle is reported exactly (an
encoder, not a position fix).

Perceived obstacles are measured relative to the vehicle and reported in
the world frame through the same localization, so they carry the current
position bias plus their own white noise `perception_sigma_m`.
"""

from __future__ import annotations

import math

import numpy as np

from common.scenario import Noise


class LocalizationNoise:
    def __init__(self, noise: Noise, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self._bias_sigma = noise.bias_xy_m / math.sqrt(2.0)
        self.bias = rng.normal(0.0, 1.0, 2) * self._bias_sigma

    def advance(self, dt: float) -> None:
        """Drift the bias by dt seconds."""
        phi = math.exp(-dt / self.noise.bias_tau_s)
        self.bias = self.bias * phi + self.rng.normal(0.0, 1.0, 2) * self._bias_sigma * math.sqrt(1.0 - phi * phi)

    def position_error(self) -> tuple[float, float]:
        """Bias plus one white-noise draw (m)."""
        white = self.rng.normal(0.0, 1.0, 2) * self.noise.sigma_xy_m
        return float(self.bias[0] + white[0]), float(self.bias[1] + white[1])

    def heading_error(self) -> float:
        return float(self.rng.normal()) * self.noise.sigma_psi_rad

    def speed_error(self) -> float:
        return float(self.rng.normal()) * self.noise.sigma_v_mps


def perception_error(noise: Noise, rng: np.random.Generator) -> tuple[float, float]:
    """White position noise of one perceived obstacle (m)."""
    d = rng.normal(0.0, 1.0, 2) * noise.perception_sigma_m
    return float(d[0]), float(d[1])
