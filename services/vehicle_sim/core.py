"""The simulated vehicle: plant, controller, command watchdog, localization, perception, ground truth.

Pure and steppable in lockstep: time comes in as arguments (`dt`, `now_s`,
seconds of sim time), randomness from the seed or Generator given at
construction. Usage (an evaluator, the service shell)::

    sim = VehicleSim(scenario, scenario.vehicle_profile(), seed=0)
    sim.apply_trajectory(trajectory, now_s)   # whenever a Trajectory arrives
    sim.step(0.02, now_s)                     # 50 Hz
    sim.localization()  -> Pose               # noisy, as published on localization/state
    sim.perception()    -> list[Obstacle]     # actors (and the fleet's other vehicles) in range, in sight, noisy
    sim.ground_truth()  -> Truth              # exact, for evaluation

Controller (docs/paper-readings.md, "Inputs and outputs (I)"): point 0 of the latest trajectory is
the immediate command; until the next trajectory the set-points follow its
time axis, steering read `steer_preview_s` ahead to cancel the actuator lag. Watchdog: when no trajectory
arrived for `watchdog_timeout_s` the speed set-point is 0 (the plant brakes
at hard_decel_mps2) and the steering angle is held.

In a fleet (services/vehicle_sim/fleet.py) every vehicle's plant advances
first (`advance`), then each learns where the others truly are
(`see_fleet`): their footprints enter its collision check and its perception.
"""

from __future__ import annotations

import math
from typing import Annotated, Protocol, Sequence

import msgspec
import numpy as np
from msgspec import Meta

from common.scenario import Scenario, load_grid
from common.schemas import Obstacle
from common.vehicle import VehicleProfile
from services.vehicle_sim import collision
from services.vehicle_sim.actors import YIELD_GAP_M, ActorTrack, build_tracks
from services.vehicle_sim.fleet import OtherVehicle, vehicle_gap
from services.vehicle_sim.noise import LocalizationNoise, perception_error
from services.vehicle_sim.occlusion import LineOfSight
from services.vehicle_sim.plant import PlantState, step_plant, wrap_angle
from services.vehicle_sim.true_world import GridCells, TrueWorld


STOPPED_MPS = 0.05  # the vehicle counts as at rest for the actors below this speed

class SimParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    # No fresh trajectory for this long (s): brake to a stop.
    watchdog_timeout_s: Annotated[float, Meta(gt=0.0, le=5.0)] = 0.3
    # The controller reads the steering set-point this far ahead on the trajectory's
    # time axis to cancel the actuator lag (s); None: the profile's steer_lag_s.
    steer_preview_s: Annotated[float, Meta(ge=0.0, le=2.0)] | None = None


class Pose(msgspec.Struct, frozen=True):
    """Localization estimate (rear axle)."""

    x: float
    y: float
    psi: float
    v: float
    delta: float


class Truth(msgspec.Struct, frozen=True):
    x: float
    y: float
    psi: float
    v: float
    delta: float
    collision: bool
    min_clearance_m: float  # footprint to nearest obstacle now; 0 when touching
    distance_travelled_m: float
    sim_time_s: float
    watchdog: bool  # the watchdog is braking the vehicle
    collision_count: int  # rising edges of `collision` so far
    vehicle_clearance_m: float = math.inf  # footprint to the nearest other vehicle of the fleet; 0 when touching


class TrajectoryLike(Protocol):
    v: Sequence[float]
    delta: Sequence[float]
    t: Sequence[float]  # seconds after the planning cycle; point 0 is the immediate command


class VehicleSim:
    def __init__(
        self,
        scenario: Scenario,
        profile: VehicleProfile | None = None,
        seed: int | np.random.Generator = 0,
        params: SimParams = SimParams(),
    ) -> None:
        self.scenario = scenario
        self.profile = profile or scenario.vehicle_profile()
        self.params = params
        rng = np.random.default_rng(seed)
        # Separate streams, so how often perception is read never changes the localization noise.
        loc_rng, self._perception_rng, actor_rng = rng.spawn(3)
        self.noise = LocalizationNoise(scenario.noise, loc_rng)
        self.tracks: list[ActorTrack] = build_tracks(scenario.actors, actor_rng)
        occupied = load_grid(scenario)
        grid = None
        if occupied is not None:
            g = scenario.world.grid
            grid = GridCells(occupied, g.resolution_m, g.origin)
        self.world = TrueWorld(scenario.world, grid)
        self._sight = LineOfSight(self.world) if scenario.perception.occlusion else None
        collision.warm_up()
        self._corners = np.asarray(self.profile.footprint_corners(), dtype=float)

        s = scenario.start
        self.state = PlantState(x=s.x, y=s.y, psi=wrap_angle(s.psi), v=s.v, delta=0.0)
        self.now_s = 0.0
        self.distance_travelled_m = 0.0
        self.collision_count = 0
        self._command: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (t, v, delta)
        self._command_s = -math.inf
        self._watchdog = True
        self._clearance_m, self._collision = 0.0, False
        self.others: tuple[OtherVehicle, ...] = ()  # the fleet's other vehicles, true, as of the last see_fleet
        self._vehicle_clearance_m = math.inf
        self._update_truth(self.now_s)

    # -- inputs ----------------------------------------------------------
    def apply_trajectory(self, trajectory: TrajectoryLike, now_s: float) -> str:
        """Take a trajectory as the command; returns '' or why it was rejected.

        Point 0 is the immediate command; the later points are the feed-forward
        preview (paper I): between planning cycles the controller follows the
        trajectory in time, and reads the steering angle `steer_preview_s` ahead
        so the steering lag does not halve the planned steering rate.
        """
        n = min(len(trajectory.v), len(trajectory.delta), len(trajectory.t))
        if n == 0:
            return "empty trajectory"
        t = np.asarray(trajectory.t[:n], dtype=float)
        v = np.asarray(trajectory.v[:n], dtype=float)
        d = np.asarray(trajectory.delta[:n], dtype=float)
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v)) and np.all(np.isfinite(d))):
            return "non-finite trajectory point"
        if n > 1 and not np.all(np.diff(t) > 0.0):
            return "trajectory times are not increasing"
        self._command = (t, v, d)
        self._command_s = now_s
        return ""

    def brake(self) -> None:
        """Drop the command: the controller brakes to a stop now, as the watchdog would, without waiting for a
        trajectory (the drive-by-wire e-brake input)."""
        self._command = None

    def set_point(self, now_s: float) -> tuple[float, float]:
        """The controller's (speed, steering) set-points at `now_s` from the latest trajectory."""
        t, v, d = self._command
        elapsed = now_s - self._command_s
        lead = self.profile.steer_lag_s if self.params.steer_preview_s is None else self.params.steer_preview_s
        return float(np.interp(t[0] + elapsed, t, v)), float(np.interp(t[0] + elapsed + lead, t, d))

    # -- time ------------------------------------------------------------
    def step(self, dt: float, now_s: float) -> None:
        """Advance by dt seconds, ending at sim time now_s."""
        self.advance(dt, now_s)
        self._update_truth(now_s)

    def see_fleet(self, others: Sequence[OtherVehicle], now_s: float) -> None:
        """After every vehicle of the fleet advanced to now_s: where the others truly are; checks contact."""
        self.others = tuple(others)
        self._update_truth(now_s)

    def advance(self, dt: float, now_s: float) -> None:
        """The plant, the noise and the actors to now_s, without the truth (`step`, or a fleet's `see_fleet`)."""
        if not dt > 0.0:
            raise ValueError(f"dt={dt} must be > 0")
        self._watchdog = self._command is None or now_s - self._command_s >= self.params.watchdog_timeout_s
        v_cmd, delta_cmd = (0.0, self.state.delta) if self._watchdog else self.set_point(now_s)
        before = self.state
        self.state = step_plant(before, v_cmd, delta_cmd, dt, self.profile)
        self.distance_travelled_m += math.hypot(self.state.x - before.x, self.state.y - before.y)
        self.noise.advance(dt)
        self.now_s = now_s
        self._yield_to_a_stopped_vehicle(dt, now_s)

    def _yield_to_a_stopped_vehicle(self, dt: float, now_s: float) -> None:
        """Hold each released actor whose step would bring it within YIELD_GAP_M of the vehicle at rest,
        closer than it was (services/vehicle_sim/actors.py)."""
        if abs(self.state.v) > STOPPED_MPS:
            return
        fp = self.footprint()
        for track in self.tracks:
            if track.release_s is None or now_s <= track.release_s:
                continue
            r = track.actor.radius_m
            was, now = track.pose(now_s - dt), track.pose(now_s)
            gap_now = collision.convex_to_disks_clearance(fp, np.array([[now.x, now.y, r]]))
            gap_was = collision.convex_to_disks_clearance(fp, np.array([[was.x, was.y, r]]))
            if gap_now < YIELD_GAP_M and gap_now < gap_was:
                track.hold(dt)

    def _update_truth(self, now_s: float) -> None:
        fp = self.footprint()
        for track in self.tracks:
            if track.release_s is None:
                p = track.pose(now_s)
                disk = np.array([[p.x, p.y, track.actor.radius_m]])
                track.maybe_trigger(now_s, max(collision.convex_to_disks_clearance(fp, disk), 0.0))
        self._vehicle_clearance_m = min((vehicle_gap(fp, o.footprint) for o in self.others), default=math.inf)
        self._clearance_m = min(self.world.clearance(fp, self._actor_disks(now_s)), self._vehicle_clearance_m)
        hit = self._clearance_m <= 0.0
        if hit and not self._collision:
            self.collision_count += 1
        self._collision = hit

    def _actor_disks(self, now_s: float) -> np.ndarray:
        rows = []
        for track in self.tracks:
            p = track.pose(now_s)
            rows.append((p.x, p.y, track.actor.radius_m))
        return np.asarray(rows, dtype=float).reshape(-1, 3)

    # -- outputs ---------------------------------------------------------
    def footprint(self) -> np.ndarray:
        """True footprint corners in the world, counter-clockwise (4, 2)."""
        s = self.state
        return collision.place_footprint(self._corners, s.x, s.y, s.psi)

    @property
    def watchdog(self) -> bool:
        return self._watchdog

    def localization(self) -> Pose:
        """Noisy estimate of the state after the last step (draws noise: call once per publication)."""
        s = self.state
        ex, ey = self.noise.position_error()
        return Pose(
            x=s.x + ex,
            y=s.y + ey,
            psi=wrap_angle(s.psi + self.noise.heading_error()),
            v=s.v + self.noise.speed_error(),
            delta=s.delta,
        )

    def sensor_position(self) -> tuple[float, float]:
        """Where the perception sensor is now: `perception.sensor_forward_m` ahead of the true rear axle."""
        s, ahead = self.state, self.scenario.perception.sensor_forward_m
        if ahead == 0.0:
            return s.x, s.y
        return s.x + ahead * math.cos(s.psi), s.y + ahead * math.sin(s.psi)

    def perception(self) -> list[Obstacle]:
        """Actors whose disk comes within the sensor range, and with `perception.occlusion` that the sensor can
        see past the static world (services/vehicle_sim/occlusion.py), in the world frame, noisy; then the fleet's
        other vehicles as the disks covering their footprints (kind "vehicle", id `{vehicle}#{k}`), the same way."""
        bias, spec = self.noise.bias, self.scenario.perception
        sx, sy = self.sensor_position()
        out = []
        for track in self.tracks:
            a, p = track.actor, track.pose(self.now_s)
            if math.hypot(p.x - sx, p.y - sy) - a.radius_m > spec.range_m:
                continue
            if self._sight is not None and not self._sight.visible((sx, sy), p.x, p.y, a.radius_m):
                continue
            ex, ey = perception_error(self.scenario.noise, self._perception_rng)
            out.append(
                Obstacle(
                    id=a.id,
                    kind=a.kind,
                    x=p.x + float(bias[0]) + ex,
                    y=p.y + float(bias[1]) + ey,
                    radius_m=a.radius_m,
                    vx=p.vx,
                    vy=p.vy,
                )
            )
        for other in self.others:
            for k, (x, y, r) in enumerate(other.disks):
                if math.hypot(x - sx, y - sy) - r > spec.range_m:
                    continue
                if self._sight is not None and not self._sight.visible((sx, sy), x, y, r):
                    continue
                ex, ey = perception_error(self.scenario.noise, self._perception_rng)
                out.append(Obstacle(id=f"{other.id}#{k}", kind="vehicle", x=float(x) + float(bias[0]) + ex,
                                    y=float(y) + float(bias[1]) + ey, radius_m=float(r), vx=other.vx, vy=other.vy))
        return out

    def actor_poses(self) -> dict[str, tuple[float, float, float]]:
        """True actor disks now: id -> (x, y, radius_m) (evaluation pictures)."""
        return {t.actor.id: (p.x, p.y, t.actor.radius_m) for t in self.tracks for p in [t.pose(self.now_s)]}

    def ground_truth(self) -> Truth:
        s = self.state
        return Truth(
            x=s.x,
            y=s.y,
            psi=s.psi,
            v=s.v,
            delta=s.delta,
            collision=self._collision,
            min_clearance_m=self._clearance_m,
            distance_travelled_m=self.distance_travelled_m,
            sim_time_s=self.now_s,
            watchdog=self._watchdog,
            collision_count=self.collision_count,
            vehicle_clearance_m=self._vehicle_clearance_m,
        )
