"""Scripted dynamic actors (scenario `[[actors]]`): where each one is at a given time.

An actor waits at `path[0]` until it is released, then walks its polyline at
`speed_mps`; at the end it stays at the last point, or with `loop = true` it
goes on around the closed polyline (last point back to the first). It is
released at `start_time_s` plus a seeded jitter in [0, start_jitter_s]; with
`trigger_distance_m` set, not before the true vehicle footprint first comes
within that distance of the actor (the caller reports that moment).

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

import math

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
        length = float(self._cum[-1])
        speed = self.actor.speed_mps
        if self.release_s is None or now_s <= self.release_s or length == 0.0 or speed == 0.0:
            x, y = self._points[0]
            return ActorPose(x=float(x), y=float(y), vx=0.0, vy=0.0)
        s = speed * max(now_s - self.release_s - self.held_s, 0.0)
        if self.actor.loop:
            s = math.fmod(s, length)
        elif s >= length:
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
