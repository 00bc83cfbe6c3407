"""Scripted dynamic actors (scenario `[[actors]]`): where each one is at a given time.

An actor waits at `path[0]` until it is released, then walks its polyline at
`speed_mps`; at the end it stays at the last point, or with `loop = true` it
goes on around the closed polyline (last point back to the first). It is
released at `start_time_s` plus a seeded jitter in [0, start_jitter_s]; with
`trigger_distance_m` set, not before the true vehicle footprint first comes
within that distance of the actor (the caller reports that moment).

What real pedestrians and vehicles do that one constant velocity does not
(scenarios/README.md, `[[actors]]`): a speed per leg (`speeds_mps`), rests at
inner points with a pause (`stops`), and smooth changes: with `accel_mps2` the
speed rises at that rate (from rest, onto a faster leg), with `decel_mps2` it
falls at that rate so that it is down to a slower leg's speed where that leg
begins, and to rest at a stop and at the path's end. Unset, a change happens at
once (the original script). The motion is a `SpeedProfile`: phases of constant
acceleration in script time, the time since the release less the time held,
found as the usual two passes (the fastest speed reachable from the last rest
under `accel_mps2`, and from which the next rest or slower leg can still be met
under `decel_mps2`, each capped by the leg's speed; the motion takes the lower).

Actors yield to a vehicle at rest: the simulator holds an actor (`hold`) for a
step that would bring it within YIELD_GAP_M of a stopped vehicle's footprint,
closer than it already is, for at most YIELD_MAX_S in all. A pedestrian does
not walk into a truck standing in its way; a moving vehicle gets no such
courtesy (a scripted crossing stays a test of the planner), and contact the
vehicle causes is a collision as ever. The bound keeps a script a script: a
vehicle that stopped on an actor's line and waits for it (an e-brake holds
while the actor is that close) would otherwise wait for ever; after it the actor
walks on, and contact counts.
"""

from __future__ import annotations

import bisect
import math
from typing import NamedTuple

import msgspec
import numpy as np

from common.scenario import Actor

YIELD_GAP_M = 0.2  # how close an actor comes to a stopped vehicle before it waits
YIELD_MAX_S = 5.0  # how long, in all, an actor waits for stopped vehicles


class ActorPose(msgspec.Struct, frozen=True):
    x: float
    y: float
    vx: float  # m/s
    vy: float


class Phase(NamedTuple):
    """Constant acceleration from script time t0 to t1: arc length s0 -> s1, speed v0 at t0."""

    t0: float
    t1: float
    s0: float
    s1: float
    v0: float
    accel: float


def _leg_pieces(length: float, cap: float, rise_from: float, fall_to: float, accel: float,
                decel: float) -> list[tuple[float, float, float, float]]:
    """One leg's motion as (x start, x end, speed^2 at the start, acceleration) pieces, x along the leg.

    u = speed^2 along the leg is min(cap^2, rise_from + 2 accel x, fall_to + 2 decel (length - x)): it rises,
    cruises, falls (or rises then falls). An infinite rate is a change at once (its term is the cap).
    """
    c = cap * cap
    x1 = 0.0 if math.isinf(accel) else min(max((c - rise_from) / (2.0 * accel), 0.0), length)
    x2 = length if math.isinf(decel) else min(max(length - (c - fall_to) / (2.0 * decel), 0.0), length)
    if x1 > x2:  # the rise meets the fall below the cap
        x1 = x2 = min(max((fall_to + 2.0 * decel * length - rise_from) / (2.0 * (accel + decel)), 0.0), length)

    def u(x: float) -> float:
        rise = c if math.isinf(accel) else rise_from + 2.0 * accel * x
        fall = math.inf if math.isinf(decel) else fall_to + 2.0 * decel * (length - x)
        return max(min(c, rise, fall), 0.0)

    pieces = [(0.0, x1, u(0.0), accel), (x1, x2, u(x1), 0.0), (x2, length, u(x2), -decel)]
    return [p for p in pieces if p[1] > p[0]]


class SpeedProfile:
    """Arc length and speed along the path against script time (see the module's docstring)."""

    def __init__(self, actor: Actor, cum: np.ndarray) -> None:
        legs = [float(x) for x in np.diff(cum)]
        speeds = list(actor.speeds_mps) or [actor.speed_mps] * len(legs)
        accel = math.inf if actor.accel_mps2 is None else actor.accel_mps2
        decel = math.inf if actor.decel_mps2 is None else actor.decel_mps2
        pauses = {stop.at: stop.pause_s for stop in actor.stops}
        self.phases: list[Phase] = []
        self.length = float(cum[-1])
        if self.length == 0.0 or 0.0 in speeds:  # a speed of 0 (only speed_mps may be 0) stays put
            return
        t = 0.0
        rests = [0, *sorted(pauses), len(legs)]  # the actor starts each run between two of these at rest
        for first, end in zip(rests[:-1], rests[1:]):
            # Backward pass: the speed^2 the motion must be down to at the end of each leg of the run.
            fall_to = [0.0] * len(legs)
            bound = 0.0
            for j in range(end - 1, first - 1, -1):
                fall_to[j] = bound
                if legs[j] > 0.0:
                    bound = min(speeds[j] ** 2, bound + 2.0 * decel * legs[j])
            u_now = 0.0  # forward: from rest
            for j in range(first, end):
                if not legs[j] > 0.0:
                    continue
                for x0, x1, u0, a in _leg_pieces(legs[j], speeds[j], min(u_now, speeds[j] ** 2), fall_to[j],
                                                 accel, decel):
                    v0 = math.sqrt(u0)
                    u_now = u0 if a == 0.0 else max(u0 + 2.0 * a * (x1 - x0), 0.0)
                    dt = (x1 - x0) / v0 if a == 0.0 else (math.sqrt(u_now) - v0) / a
                    s1 = float(cum[j + 1]) if x1 == legs[j] else float(cum[j]) + x1
                    self._append(Phase(t, t + dt, float(cum[j]) + x0, s1, v0, a))
                    t += dt
            if pauses.get(end, 0.0) > 0.0:
                s_end = float(cum[end])
                self.phases.append(Phase(t, t + pauses[end], s_end, s_end, 0.0, 0.0))
                t += pauses[end]

    def _append(self, phase: Phase) -> None:
        last = self.phases[-1] if self.phases else None
        if last is not None and last.accel == 0.0 == phase.accel and last.v0 == phase.v0:
            self.phases[-1] = last._replace(t1=phase.t1, s1=phase.s1)  # one cruise across legs of the same speed
        else:
            self.phases.append(phase)

    @property
    def duration_s(self) -> float:
        return self.phases[-1].t1 if self.phases else 0.0

    def at(self, script_s: float, endless: bool = False) -> tuple[float, float, bool]:
        """(arc length, speed, at the end) after script_s seconds of motion; `endless` (a loop): the last
        phase runs on past the path's length."""
        if not self.phases:
            return 0.0, 0.0, False
        i = max(bisect.bisect_right([p.t0 for p in self.phases], script_s) - 1, 0)
        p = self.phases[i]
        final = i == len(self.phases) - 1
        dt = script_s - p.t0
        if p.accel < 0.0 and script_s >= p.t1:  # the last braking phase is over: at rest
            return p.s1, 0.0, final
        s = p.s0 + p.v0 * dt + 0.5 * p.accel * dt * dt
        if final and not endless and p.accel >= 0.0 and s >= self.length:
            return self.length, 0.0, True
        return min(s, p.s1), max(p.v0 + p.accel * dt, 0.0), False


class ActorTrack:
    """One actor's script and its release time (None until released)."""

    def __init__(self, actor: Actor, jitter_s: float) -> None:
        self.actor = actor
        self.jitter_s = jitter_s
        pts = [tuple(p) for p in actor.path]
        if actor.loop and len(pts) > 1:
            pts.append(pts[0])
        self._points = np.asarray(pts, dtype=float)
        seg = np.linalg.norm(np.diff(self._points, axis=0), axis=1)
        self._cum = np.concatenate([[0.0], np.cumsum(seg)])
        self.profile = SpeedProfile(actor, self._cum)
        timed = actor.trigger_distance_m is None
        self.release_s: float | None = actor.start_time_s + jitter_s if timed else None
        self.held_s = 0.0  # time spent waiting for a stopped vehicle since the release

    def hold(self, dt: float) -> None:
        """Wait dt where it is (its script resumes from there), while it has waited less than YIELD_MAX_S."""
        if self.held_s < YIELD_MAX_S:
            self.held_s += dt

    def maybe_trigger(self, now_s: float, gap_to_vehicle_m: float) -> None:
        """Release a distance-triggered actor once the vehicle is close enough (and not before start_time_s)."""
        trigger = self.actor.trigger_distance_m
        if self.release_s is None and trigger is not None and now_s >= self.actor.start_time_s:
            if gap_to_vehicle_m <= trigger:
                self.release_s = now_s + self.jitter_s

    def pose(self, now_s: float) -> ActorPose:
        profile = self.profile
        if self.release_s is None or now_s <= self.release_s or not profile.phases:
            x, y = self._points[0]
            return ActorPose(x=float(x), y=float(y), vx=0.0, vy=0.0)
        script_s = max(now_s - self.release_s - self.held_s, 0.0)
        if self.actor.loop and len(profile.phases) > 1:  # speeds per leg: the lap repeats in time
            script_s = math.fmod(script_s, profile.duration_s)
        s, speed, at_end = profile.at(script_s, endless=self.actor.loop)
        if self.actor.loop:
            s = math.fmod(s, profile.length)
        elif at_end:
            x, y = self._points[-1]
            return ActorPose(x=float(x), y=float(y), vx=0.0, vy=0.0)
        i = int(np.searchsorted(self._cum, s, side="right")) - 1
        i = min(max(i, 0), len(self._points) - 2)
        a, b = self._points[i], self._points[i + 1]
        seg_len = self._cum[i + 1] - self._cum[i]
        direction = (b - a) / seg_len if seg_len > 0.0 else np.zeros(2)
        p = a + direction * (s - self._cum[i])
        return ActorPose(x=float(p[0]), y=float(p[1]), vx=float(direction[0] * speed), vy=float(direction[1] * speed))


def build_tracks(actors: list[Actor], rng: np.random.Generator) -> list[ActorTrack]:
    """One track per actor; the jitter draws come from `rng` in actor order."""
    return [ActorTrack(a, float(rng.uniform(0.0, a.start_jitter_s)) if a.start_jitter_s > 0 else 0.0) for a in actors]
