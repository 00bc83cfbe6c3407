"""Paths as pieces of constant steering, and their dense sampling (the output contract's arrays).

A `Piece` starts at a body pose (x, y, psi: rear axle, body heading), runs
`length` metres in `direction` (+1 forward, -1 reverse) at steering curvature
`c` (tan(delta) / wheelbase, left positive). Kinematics: psi' = direction x c
per metre, so the path's curvature along travel is kappa = direction x c
(the GlobalPath convention: steering curvature = direction x kappa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.global_planner.strategies.base import DensePath

_EPS = 1e-9


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@dataclass(frozen=True)
class Piece:
    x: float
    y: float
    psi: float
    length: float
    c: float
    direction: int

    def at(self, s):
        """Body poses at arc lengths s (array) along the piece."""
        s = np.asarray(s, dtype=float)
        psi = self.psi + self.direction * self.c * s
        if abs(self.c) < _EPS:
            x = self.x + self.direction * s * math.cos(self.psi)
            y = self.y + self.direction * s * math.sin(self.psi)
        else:
            x = self.x + (np.sin(psi) - math.sin(self.psi)) / self.c
            y = self.y - (np.cos(psi) - math.cos(self.psi)) / self.c
        return x, y, psi

    def end(self) -> tuple[float, float, float]:
        x, y, psi = self.at(self.length)
        return float(x), float(y), float(psi)


def chain(x: float, y: float, psi: float, moves: list[tuple[float, float, int]]) -> list[Piece]:
    """Pieces of (length, c, direction) moves from a pose, each starting where the last ended."""
    out = []
    for length, c, d in moves:
        if length <= _EPS:
            continue
        p = Piece(x, y, psi, length, c, d)
        out.append(p)
        x, y, psi = p.end()
    return out


def sample_poses(pieces: list[Piece], step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Body poses every <= step along the pieces, both ends included (for collision checks)."""
    xs, ys, ps = [], [], []
    for p in pieces:
        n = max(int(math.ceil(p.length / step)), 1)
        x, y, psi = p.at(np.linspace(0.0, p.length, n + 1))
        xs.append(x)
        ys.append(y)
        ps.append(psi)
    if not xs:
        return np.empty(0), np.empty(0), np.empty(0)
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ps)


def densify(pieces: list[Piece], v_forward: float, v_reverse: float, spacing: float,
            out: DensePath | None = None) -> DensePath:
    """The dense path of the pieces: points every <= spacing; a direction change starts a segment and its
    cusp point appears twice (once ending one segment, once starting the next)."""
    out = out if out is not None else DensePath()
    pieces = [p for p in pieces if p.length > _EPS]
    segment = (out.segment_id[-1] + 1) if out.segment_id else 0
    i = 0
    while i < len(pieces):
        j = i
        while j + 1 < len(pieces) and pieces[j + 1].direction == pieces[i].direction:
            j += 1
        d = pieces[i].direction
        v = v_forward if d > 0 else v_reverse
        for p in pieces[i:j + 1]:
            n = max(int(math.ceil(p.length / spacing - 1e-9)), 1)
            x, y, psi = p.at(p.length * np.arange(n) / n)
            _emit(out, x, y, psi, d * p.c, v, d, segment)
        last = pieces[j]
        ex, ey, epsi = last.end()
        _emit(out, [ex], [ey], [epsi], d * last.c, v, d, segment)
        segment += 1
        i = j + 1
    return out


def _emit(out: DensePath, x, y, psi, kappa: float, v: float, d: int, segment: int) -> None:
    n = len(x)
    out.x.extend(float(a) for a in x)
    out.y.extend(float(a) for a in y)
    out.psi.extend(wrap(float(a)) for a in psi)
    out.kappa.extend([float(kappa)] * n)
    out.v_max.extend([float(v)] * n)
    out.direction.extend([int(d)] * n)
    out.segment_id.extend([segment] * n)


def total_length(pieces: list[Piece]) -> float:
    return sum(p.length for p in pieces)
