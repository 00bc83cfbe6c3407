"""Reeds-Shepp paths (our own, a documented subset of the 48 words).

Reeds and Shepp ("Optimal paths for a car that goes both forwards and
backwards", 1990) show the shortest path between two poses at a bounded
turning radius is one of 48 words of arcs (C, at the minimum radius) and
straights (S), with cusps (|). We compute the families

- CSC: L+S+L+ and L+S+R+ (formulas 8.1, 8.2),
- CCC: L+R-L (8.3) and its "backwards" reading (8.4), i.e. C|C|C, C|CC, CC|C, and
- CCSC: L+R-(pi/2)S-L- and L+R-(pi/2)S-R- (8.9, 8.10), i.e. C|C(pi/2)SC and CSC(pi/2)|C,

each under the paper's three symmetries (timeflip: all directions reversed;
reflect: left and right swapped; backwards: the word read in reverse), which
gives 36 of the 48 words. Left out: CCCC (8.7, 8.8) and CCSCC (8.11). Why
that is enough here: this module serves the hybrid A* search's analytic
expansion (a collision-free connection to the goal pose; the search itself
supplies extra cusps), its heuristic near the goal and its shortcut
smoothing, where an occasionally non-optimal word costs a little length, not
a failure; the words kept include the manoeuvres the planner must make: a
reverse C-S-C into a bay (timeflipped CSC), a forward arc, cusp and reverse
arc-and-straight into it (C|C(pi/2)SC) and the three-point turn (C|C|C).

Units: poses are normalised by the turning radius; a word's segment length is
signed (+ forward, - reverse), in radians for arcs and radius units for straights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from services.global_planner.strategies.pieces import Piece, chain

_ZERO = 1e-10


def _mod2pi(a: float) -> float:
    """Into (-pi, pi]."""
    v = math.fmod(a, 2 * math.pi)
    if v < -math.pi:
        v += 2 * math.pi
    elif v > math.pi:
        v -= 2 * math.pi
    return v


def _polar(x: float, y: float) -> tuple[float, float]:
    return math.hypot(x, y), math.atan2(y, x)


def _lp_sp_lp(x, y, phi):
    u, t = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if t >= -_ZERO:
        v = _mod2pi(phi - t)
        if v >= -_ZERO:
            return t, u, v
    return None


def _lp_sp_rp(x, y, phi):
    u1, t1 = _polar(x + math.sin(phi), y - 1.0 - math.cos(phi))
    u1 = u1 * u1
    if u1 >= 4.0:
        u = math.sqrt(u1 - 4.0)
        theta = math.atan2(2.0, u)
        t = _mod2pi(t1 + theta)
        v = _mod2pi(t - phi)
        if t >= -_ZERO and v >= -_ZERO:
            return t, u, v
    return None


def _lp_rm_l(x, y, phi):
    u1, theta = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if u1 <= 4.0:
        u = -2.0 * math.asin(0.25 * u1)
        t = _mod2pi(theta + 0.5 * u + math.pi)
        v = _mod2pi(phi - t + u)
        if t >= -_ZERO and u <= _ZERO:
            return t, u, v
    return None


def _lp_rm_sm_lm(x, y, phi):
    """L+ R-(pi/2) S- L- (formula 8.9): the lengths of the four segments."""
    rho, theta = _polar(x - math.sin(phi), y - 1.0 + math.cos(phi))
    if rho >= 2.0:
        r = math.sqrt(rho * rho - 4.0)
        u = 2.0 - r
        t = _mod2pi(theta + math.atan2(r, -2.0))
        v = _mod2pi(phi - math.pi / 2 - t)
        if t >= -_ZERO and u <= _ZERO and v <= _ZERO:
            return t, -math.pi / 2, u, v
    return None


def _lp_rm_sm_rm(x, y, phi):
    """L+ R-(pi/2) S- R- (formula 8.10)."""
    rho, theta = _polar(-(y - 1.0 - math.cos(phi)), x + math.sin(phi))
    if rho >= 2.0:
        t = theta
        u = 2.0 - rho
        v = _mod2pi(t + math.pi / 2 - phi)
        if t >= -_ZERO and u <= _ZERO and v <= _ZERO:
            return t, -math.pi / 2, u, v
    return None


_SWAP = str.maketrans("LR", "RL")


@dataclass(frozen=True)
class Word:
    """A Reeds-Shepp word: letters (L, S, R) and signed lengths (normalised)."""

    letters: str
    lengths: tuple[float, ...]

    @property
    def length(self) -> float:
        return sum(abs(v) for v in self.lengths)


def words(x: float, y: float, phi: float) -> list[Word]:
    """Every word of the subset reaching (x, y, phi) from the origin heading 0, shortest first."""
    found: list[Word] = []

    def add(letters, lengths):
        found.append(Word(letters, tuple(lengths)))

    def four(fn, letters, gx, gy, gphi, backwards=False):
        for sx, sy, sphi, flip_letters, sign in ((1, 1, 1, False, 1), (-1, 1, -1, False, -1),
                                                 (1, -1, -1, True, 1), (-1, -1, 1, True, -1)):
            r = fn(sx * gx, sy * gy, sphi * gphi)
            if r is None:
                continue
            lengths = [sign * v for v in (reversed(r) if backwards else r)]
            word = letters[::-1] if backwards else letters
            add(word.translate(_SWAP) if flip_letters else word, lengths)

    four(_lp_sp_lp, "LSL", x, y, phi)
    four(_lp_sp_rp, "LSR", x, y, phi)
    four(_lp_rm_l, "LRL", x, y, phi)
    xb = x * math.cos(phi) + y * math.sin(phi)
    yb = x * math.sin(phi) - y * math.cos(phi)
    four(_lp_rm_l, "LRL", xb, yb, phi, backwards=True)
    four(_lp_rm_sm_lm, "LRSL", x, y, phi)
    four(_lp_rm_sm_rm, "LRSR", x, y, phi)
    four(_lp_rm_sm_lm, "LRSL", xb, yb, phi, backwards=True)
    four(_lp_rm_sm_rm, "LRSR", xb, yb, phi, backwards=True)
    found.sort(key=lambda w: w.length)
    return found


def connections(start: tuple[float, float, float], goal: tuple[float, float, float], radius: float,
                forward_only: bool = False, limit: int | None = None) -> list[list[Piece]]:
    """Piece chains from start to goal (body poses), shortest first; forward_only drops words with reverse."""
    dx, dy = goal[0] - start[0], goal[1] - start[1]
    c, s = math.cos(start[2]), math.sin(start[2])
    x, y = (c * dx + s * dy) / radius, (-s * dx + c * dy) / radius
    phi = _mod2pi(goal[2] - start[2])
    out = []
    for w in words(x, y, phi):
        if forward_only and any(v < -_ZERO for v in w.lengths):
            continue
        out.append(word_pieces(start, w, radius))
        if limit is not None and len(out) >= limit:
            break
    return out


def word_pieces(start: tuple[float, float, float], w: Word, radius: float) -> list[Piece]:
    moves = []
    for letter, v in zip(w.letters, w.lengths):
        c = {"L": 1.0 / radius, "R": -1.0 / radius, "S": 0.0}[letter]
        moves.append((abs(v) * radius, c, 1 if v >= 0 else -1))
    return chain(start[0], start[1], start[2], moves)
