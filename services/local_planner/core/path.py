"""A global path prepared for tracking: arc length and direction segments.

Derived once per path revision (deterministic, so caching it changes no
result). Segments are maximal runs of equal (segment_id, direction); a
direction change is a cusp where the vehicle stops before switching.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.local_planner.core.inputs import PathIn


class PathError(ValueError):
    """The path cannot be planned on; the message names what is wrong."""


@dataclass(frozen=True)
class PreparedPath:
    path: PathIn
    s: np.ndarray  # cumulative arc length at each waypoint [m]
    seg_start: np.ndarray  # index of the first waypoint of each waypoint's segment
    seg_end: np.ndarray  # index of the last waypoint of each waypoint's segment
    total_arc: float
    psi_unwrapped: np.ndarray  # body heading without 2 pi jumps, for interpolation

    @property
    def n(self) -> int:
        return int(self.s.shape[0])

    @property
    def last(self) -> int:
        return self.n - 1

    def is_final_segment(self, i: int) -> bool:
        return int(self.seg_end[i]) == self.last


def prepare_path(path: PathIn) -> PreparedPath:
    n = path.x.shape[0]
    if n < 2:
        raise PathError(f"path has {n} waypoint(s); at least 2 are needed")
    for name in ("y", "psi", "v_max", "kappa", "direction", "segment_id"):
        if getattr(path, name).shape[0] != n:
            raise PathError(f"path field {name} has {getattr(path, name).shape[0]} entries, x has {n}")
    for name in ("x", "y", "psi", "v_max", "kappa"):
        if not np.all(np.isfinite(getattr(path, name))):
            raise PathError(f"path field {name} has non-finite values")
    if np.any(path.v_max < 0):
        raise PathError("path field v_max has negative values")
    if not np.all(np.isin(path.direction, (-1, 1))):
        raise PathError("path field direction must be +1 or -1 at every waypoint")
    step = np.hypot(np.diff(path.x), np.diff(path.y))
    s = np.concatenate(([0.0], np.cumsum(step)))
    change = (np.diff(path.segment_id) != 0) | (np.diff(path.direction) != 0)
    starts = np.concatenate(([0], np.nonzero(change)[0] + 1))
    ends = np.concatenate((starts[1:] - 1, [n - 1]))
    seg_of = np.repeat(np.arange(starts.shape[0]), np.diff(np.concatenate((starts, [n]))))
    return PreparedPath(path=path, s=s, seg_start=starts[seg_of], seg_end=ends[seg_of], total_arc=float(s[-1]),
                        psi_unwrapped=np.unwrap(path.psi))
