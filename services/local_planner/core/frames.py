"""Which frame of a time-indexed tile each rollout step reads (docs/wire-rules.md, "Time-indexed tiles").

Frame k of a tile is the cost k * frame_step_s after the tile's stamp, and the tile is `age_s` old when the
cycle uses it, so swept point j (j = 1..N, j * dt after the cycle) is t_j = j * dt + age_s after the stamp and
reads frame min(floor(t_j / frame_step_s + 0.5), frames - 1): the nearest frame, a tie to the later one.
age_s comes from recorded stamps only (the cycle time and the tile's header stamp), never from a clock, so
replay picks the same frames.

Who reads which frame: the stage 6 sweep (hard cut and C_obs) each step its own (`step_frames`); the blockage
search frame 0, what blocks the route now (core/blockage.py); the lookahead's tile reach only the tile's shape,
the same in every frame; the e-brake bypass and the completion rules read no tile at all (the e-brake holds
the vehicle where it is, completion is the route and the state).
"""

from __future__ import annotations

import math

import numpy as np

from services.local_planner.core.inputs import TileIn


def tile_age_s(cycle_ns: int, stamp_ns: int) -> float:
    """How old the tile is at the cycle [s]; a tile stamped after the cycle (another host's clock ahead) is
    taken as fresh, never as read from the future."""
    return max(0, cycle_ns - stamp_ns) * 1e-9


def step_frames(tile: TileIn, n_steps: int, dt: float) -> np.ndarray:
    """(n_steps,) int64: the frame swept point j = k + 1 reads; all 0 for a one-frame tile."""
    n = tile.n_frames
    if n == 1:
        return np.zeros(n_steps, np.int64)
    t = dt * np.arange(1, n_steps + 1, dtype=np.float64) + tile.age_s
    return np.minimum(np.floor(t / tile.frame_step_s + 0.5), n - 1).astype(np.int64)


def frames_valid(tile: TileIn) -> bool:
    """The frames are what the sweep can read: a C-contiguous float32 stack of data's shape (data is its frame 0
    by construction: wire.tile_in), a positive step, and a finite, non-negative age."""
    if not (math.isfinite(tile.age_s) and tile.age_s >= 0.0):
        return False
    f = tile.frames
    if f is None:
        return True
    return (f.ndim == 3 and f.dtype == np.float32 and f.shape[1:] == tile.data.shape and f.flags.c_contiguous
            and math.isfinite(tile.frame_step_s) and tile.frame_step_s > 0.0)
