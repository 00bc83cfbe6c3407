"""Multi-object tracking of perceived obstacles: a constant-velocity Kalman filter per track.

State per track: position and velocity (x, y, vx, vy) at the stamp of its last
update. The motion model, the process noise (white acceleration of spectral
density `accel_sigma^2`), the measurement (position, and velocity when the
perception reports one) and the initial covariance are all separable by axis,
so the 4x4 covariance is two independent 2x2 blocks [[pp, pv], [pv, vv]] and
stays so: every step below is a few scalar formulas per axis (no BLAS, no
matrix inverse), which makes them exactly reproducible on any machine (the
training command must reproduce the shipped model's hash) and checkable by hand
(tests/unit/test_predictive_tracker.py).

Per perception message (time t = its own header stamp):

1. every live track's state is predicted to t (not stored: a missed track
   keeps its last update and is predicted from there);
2. gating: a measurement may go to a track only when the squared Mahalanobis
   distance of the position innovation, dx^2 / (pp_x + r) + dy^2 / (pp_y + r),
   is <= `gate_chi2` (2 degrees of freedom). Position only: a velocity jump
   (an actor turning a corner) must not break its track into two;
3. assignment: the minimum total distance over gated pairs (Hungarian, the
   small implementation in `assign`: a few obstacles, O(n^3) is nothing, and
   it never steals a measurement from the track it suits best the way greedy
   nearest-first can when two pedestrians pass close);
4. assigned tracks are updated; unassigned measurements start tentative
   tracks (position from the measurement, velocity from it too when measured,
   else 0 with `init_speed_sigma_mps`);
5. a track is confirmed after `confirm_hits` updates; a tentative track that
   misses once is dropped, a confirmed one after `max_coast_s` without an
   update (it survives dropouts of a few frames, predicted meanwhile).

Determinism: tracks are kept sorted by their integer id (assigned in birth
order); measurements are taken in message order; nothing iterates a dict.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec
from msgspec import Meta

from common.schemas import Obstacle

NS = 1e-9
BIG = 1e6  # cost of a pair outside the gate (gated costs are <= gate_chi2 <= 1000; 1e18 would swamp them)


class TrackerParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    # Position measurement noise, 1 sigma per axis [m].
    meas_sigma_m: Annotated[float, Meta(gt=0.0, le=5.0)] = 0.1
    # Velocity measurement noise, 1 sigma per axis [m/s]; used when measure_velocity.
    meas_speed_sigma_mps: Annotated[float, Meta(gt=0.0, le=10.0)] = 0.2
    # Take the perceived vx, vy as a measurement (a perception that reports none: false).
    measure_velocity: bool = True
    # White acceleration process noise, 1 sigma [m/s^2].
    accel_sigma_mps2: Annotated[float, Meta(gt=0.0, le=20.0)] = 1.5
    # Initial velocity uncertainty of a track when velocity is not measured [m/s].
    init_speed_sigma_mps: Annotated[float, Meta(gt=0.0, le=30.0)] = 2.0
    # Gate on the squared Mahalanobis distance of the position innovation (2 dof; 13.8 = 99.9 %).
    gate_chi2: Annotated[float, Meta(gt=0.0, le=1000.0)] = 13.8
    # Updates until a track is confirmed (1: at once).
    confirm_hits: Annotated[int, Meta(ge=1, le=20)] = 2
    # A confirmed track without an update for longer than this is dropped [s].
    max_coast_s: Annotated[float, Meta(ge=0.0, le=5.0)] = 0.5
    # Filtered velocities kept per track for the motion model's features [s].
    history_s: Annotated[float, Meta(ge=0.0, le=10.0)] = 1.0


class Axis(msgspec.Struct, frozen=True):
    """One axis of a track: position, velocity and their covariance [[pp, pv], [pv, vv]]."""

    p: float
    v: float
    pp: float
    pv: float
    vv: float

    def predict(self, dt: float, q: float) -> "Axis":
        """dt ahead under constant velocity; q = accel_sigma^2 (white acceleration, continuous)."""
        pp = self.pp + 2.0 * dt * self.pv + dt * dt * self.vv + q * dt * dt * dt / 3.0
        pv = self.pv + dt * self.vv + q * dt * dt / 2.0
        vv = self.vv + q * dt
        return Axis(self.p + dt * self.v, self.v, pp, pv, vv)

    def update_position(self, z: float, r: float) -> "Axis":
        """Kalman update with a position measurement of variance r."""
        s = self.pp + r
        kp, kv = self.pp / s, self.pv / s
        y = z - self.p
        return Axis(self.p + kp * y, self.v + kv * y, (1.0 - kp) * self.pp, (1.0 - kp) * self.pv,
                    self.vv - kv * self.pv)

    def update_full(self, zp: float, zv: float, rp: float, rv: float) -> "Axis":
        """Kalman update with a position and a velocity measurement (variances rp, rv, independent)."""
        # S = P + R (2x2), K = P S^-1, P' = (I - K) P = P - P S^-1 P.
        s11, s12, s22 = self.pp + rp, self.pv, self.vv + rv
        det = s11 * s22 - s12 * s12
        i11, i12, i22 = s22 / det, -s12 / det, s11 / det
        k11 = self.pp * i11 + self.pv * i12
        k12 = self.pp * i12 + self.pv * i22
        k21 = self.pv * i11 + self.vv * i12
        k22 = self.pv * i12 + self.vv * i22
        yp, yv = zp - self.p, zv - self.v
        pp = self.pp - (k11 * self.pp + k12 * self.pv)
        pv = self.pv - (k11 * self.pv + k12 * self.vv)
        vv = self.vv - (k21 * self.pv + k22 * self.vv)
        return Axis(self.p + k11 * yp + k12 * yv, self.v + k21 * yp + k22 * yv, pp, pv, vv)


class Track(msgspec.Struct, frozen=True):
    id: int
    obstacle_id: str  # the perceived id of the measurement it last took (what an assessment names)
    kind: str
    radius_m: float
    x: Axis
    y: Axis
    stamp_ns: int  # of its last update
    hits: int
    born_ns: int
    # Filtered velocities at past updates, oldest first: (stamp_ns, vx, vy), within history_s of the last.
    history: tuple[tuple[int, float, float], ...] = ()

    def confirmed(self, params: TrackerParams) -> bool:
        return self.hits >= params.confirm_hits

    def coasting_ok(self, t_ns: int, params: TrackerParams) -> bool:
        """At most max_coast_s since the last update (in integer ns: 0.4 s - 0.1 s is not above 0.3 s)."""
        return t_ns - self.stamp_ns <= round(params.max_coast_s * 1e9)

    def at(self, t_ns: int, params: TrackerParams) -> tuple[Axis, Axis]:
        """The state predicted to t_ns (>= stamp_ns; earlier is taken as now)."""
        dt = max(t_ns - self.stamp_ns, 0) * NS
        q = params.accel_sigma_mps2 ** 2
        return self.x.predict(dt, q), self.y.predict(dt, q)


class Tracks(msgspec.Struct, frozen=True):
    """All tracks of one vehicle's threat service, sorted by id, and the next id to give."""

    tracks: tuple[Track, ...] = ()
    next_id: int = 1
    stamp_ns: int | None = None  # of the last message folded in


def finite(ob: Obstacle) -> bool:
    return all(math.isfinite(v) for v in (ob.x, ob.y, ob.vx, ob.vy, ob.radius_m))


def _birth(tid: int, ob: Obstacle, t_ns: int, params: TrackerParams) -> Track:
    r = params.meas_sigma_m ** 2
    if params.measure_velocity:
        vv = params.meas_speed_sigma_mps ** 2
        vx, vy = ob.vx, ob.vy
    else:
        vv = params.init_speed_sigma_mps ** 2
        vx = vy = 0.0
    return Track(id=tid, obstacle_id=ob.id, kind=ob.kind, radius_m=ob.radius_m, x=Axis(ob.x, vx, r, 0.0, vv),
                 y=Axis(ob.y, vy, r, 0.0, vv), stamp_ns=t_ns, hits=1, born_ns=t_ns, history=((t_ns, vx, vy),))


def _update(track: Track, ax: Axis, ay: Axis, ob: Obstacle, t_ns: int, params: TrackerParams) -> Track:
    r = params.meas_sigma_m ** 2
    if params.measure_velocity:
        rv = params.meas_speed_sigma_mps ** 2
        nx, ny = ax.update_full(ob.x, ob.vx, r, rv), ay.update_full(ob.y, ob.vy, r, rv)
    else:
        nx, ny = ax.update_position(ob.x, r), ay.update_position(ob.y, r)
    keep_from = t_ns - int(round(params.history_s * 1e9))
    history = tuple(h for h in track.history if h[0] >= keep_from) + ((t_ns, nx.v, ny.v),)
    return Track(id=track.id, obstacle_id=ob.id, kind=ob.kind, radius_m=ob.radius_m, x=nx, y=ny, stamp_ns=t_ns,
                 hits=track.hits + 1, born_ns=track.born_ns, history=history)


def gate_distance(ax: Axis, ay: Axis, ob: Obstacle, params: TrackerParams) -> float:
    """Squared Mahalanobis distance of the position innovation (the covariance is diagonal across axes)."""
    r = params.meas_sigma_m ** 2
    dx, dy = ob.x - ax.p, ob.y - ay.p
    return dx * dx / (ax.pp + r) + dy * dy / (ay.pp + r)


def assign(cost: list[list[float]]) -> list[int]:
    """Minimum-cost assignment of rows to columns (Hungarian method with potentials, O(n^2 m)).

    `cost` is n rows x m columns; returns for each row its column, or -1. Pairs at BIG or more count as
    forbidden: a row whose best is forbidden gets -1. Ties go to the lower index (the loop order), so the
    result is a function of the matrix alone.
    """
    n = len(cost)
    m = len(cost[0]) if n else 0
    if n == 0 or m == 0:
        return [-1] * n
    transpose = n > m  # the method below needs rows <= columns
    a = [list(col) for col in zip(*cost)] if transpose else cost
    rows, cols = (m, n) if transpose else (n, m)
    inf = math.inf
    u = [0.0] * (rows + 1)
    v = [0.0] * (cols + 1)
    match = [0] * (cols + 1)  # match[j]: the row (1-based) holding column j; 0: none
    way = [0] * (cols + 1)
    for i in range(1, rows + 1):
        match[0] = i
        j0 = 0
        minv = [inf] * (cols + 1)
        used = [False] * (cols + 1)
        while True:
            used[j0] = True
            i0 = match[j0]
            delta, j1 = inf, 0
            for j in range(1, cols + 1):
                if not used[j]:
                    cur = a[i0 - 1][j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j], way[j] = cur, j0
                    if minv[j] < delta:
                        delta, j1 = minv[j], j
            for j in range(cols + 1):
                if used[j]:
                    u[match[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if match[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            match[j0] = match[j1]
            j0 = j1
    out = [-1] * n
    for j in range(1, cols + 1):
        i = match[j]
        if i == 0:
            continue
        row, col = (j - 1, i - 1) if transpose else (i - 1, j - 1)
        if cost[row][col] < BIG:
            out[row] = col
    return out


def step(tracks: Tracks, obstacles: list[Obstacle], t_ns: int, params: TrackerParams) -> Tracks:
    """Fold one perception message (stamp t_ns) into the tracks (the module docstring's steps)."""
    if tracks.stamp_ns is not None and t_ns < tracks.stamp_ns:
        return tracks  # out of order: an older message never moves the tracks back
    meas = [ob for ob in obstacles if finite(ob)]
    live = [tr for tr in tracks.tracks if tr.coasting_ok(t_ns, params)]
    predicted = [tr.at(t_ns, params) for tr in live]
    cost = [[d if (d := gate_distance(ax, ay, ob, params)) <= params.gate_chi2 else BIG for ob in meas]
            for ax, ay in predicted]
    assigned = assign(cost) if live and meas else [-1] * len(live)
    taken = set()
    out: list[Track] = []
    for tr, (ax, ay), j in zip(live, predicted, assigned):
        if j >= 0:
            out.append(_update(tr, ax, ay, meas[j], t_ns, params))
            taken.add(j)
        elif tr.confirmed(params):
            out.append(tr)  # coasting: kept at its last update, predicted from there
    next_id = tracks.next_id
    for j, ob in enumerate(meas):
        if j not in taken:
            out.append(_birth(next_id, ob, t_ns, params))
            next_id += 1
    return Tracks(tracks=tuple(out), next_id=next_id, stamp_ns=t_ns)
