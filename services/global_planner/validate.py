"""The output contract every strategy's path meets, checked in one place.

`path_problems(path, vehicle, params, static)` lists what is wrong with a
DensePath (empty = the contract holds): equal-length finite arrays; direction
+1/-1; segment ids that start at 0 and step by one exactly where the direction
changes; spacing <= max_spacing_m; |kappa| within the vehicle's limit
(1 / min_turn_radius_m); heading and curvature that agree with the points
(the body heading along travel, or against it in reverse; the heading change
between points = kappa x spacing); and, when a raster is given, the footprint
clear of the world by clearance_margin_m at every point (footprint.py), but
for a path that starts nearer than that (a vehicle stopped by a blockage): in
its first segment, until it is clearance_margin_m clear for good, it may come
no nearer than its start, less one cell (`leaving_problem`).
The core runs it on every plan; the tests run it on every strategy.
"""

from __future__ import annotations


import numpy as np

from common.vehicle import VehicleProfile
from common.world import StaticMap
from services.global_planner.footprint import footprint_clearance
from services.global_planner.strategies.base import DensePath, PlannerParams

FIELDS = ("x", "y", "psi", "kappa", "v_max", "direction", "segment_id")


def wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


def path_problems(path: DensePath, vehicle: VehicleProfile, params: PlannerParams,
                  static: StaticMap | None = None) -> list[str]:
    lengths = {f: len(getattr(path, f)) for f in FIELDS}
    if len(set(lengths.values())) != 1:
        return [f"arrays of different lengths: {lengths}"]
    n = lengths["x"]
    if n < 2:
        return [f"a path needs at least 2 points, got {n}"]
    p = {f: np.asarray(getattr(path, f), dtype=float) for f in FIELDS}
    bad = [f for f in ("x", "y", "psi", "kappa", "v_max") if not np.isfinite(p[f]).all()]
    if bad:
        return [f"non-finite values in {', '.join(bad)}"]
    problems: list[str] = []
    d, seg = p["direction"], p["segment_id"]
    if not np.isin(d, (1, -1)).all():
        problems.append("direction values other than +1/-1")
    change = np.diff(d) != 0
    step = np.diff(seg)
    if seg[0] != 0 or not np.array_equal(step != 0, change) or (step[step != 0] != 1).any():
        problems.append("segment_id must start at 0 and step by 1 exactly where the direction changes")
    ds = np.hypot(np.diff(p["x"]), np.diff(p["y"]))
    if ds.max() > params.max_spacing_m + 1e-9:
        i = int(ds.argmax())
        problems.append(f"spacing {ds[i]:.3f} m after point {i} exceeds max_spacing_m={params.max_spacing_m}")
    k_max = 1.0 / vehicle.min_turn_radius_m
    if np.abs(p["kappa"]).max() > k_max * (1 + 1e-6):
        i = int(np.abs(p["kappa"]).argmax())
        problems.append(f"|kappa|={abs(p['kappa'][i]):.3f} 1/m at point {i} exceeds the vehicle's "
                        f"{k_max:.3f} 1/m (min turning radius {vehicle.min_turn_radius_m:.2f} m)")
    same = ~change & (ds > 1e-6)
    if same.any():
        travel = np.arctan2(np.diff(p["y"]), np.diff(p["x"]))
        dpsi = wrap(np.diff(p["psi"]))
        mid = p["psi"][:-1] + dpsi / 2
        along = np.cos(wrap(mid - travel)) * d[:-1]
        if (along[same] < 0.9).any():
            i = int(np.flatnonzero(same & (along < 0.9))[0])
            problems.append(f"heading at point {i} does not follow the path (direction {int(d[i])})")
        mismatch = np.abs(dpsi - p["kappa"][:-1] * ds) > 0.01 + 0.05 * np.abs(dpsi)
        if (mismatch & same).any():
            i = int(np.flatnonzero(mismatch & same)[0])
            problems.append(f"kappa at point {i} ({p['kappa'][i]:.3f}) does not match the heading change")
    if static is not None:
        clear = footprint_clearance(static, vehicle, p["x"], p["y"], p["psi"])
        margin = params.clearance_margin_m - 1e-9
        first = seg == seg[0]  # the first segment: the way a vehicle stopped near an obstacle leaves it
        near = np.flatnonzero(first & (clear < margin))
        leaving = int(near[-1]) + 1 if len(near) and near[0] == 0 else 0  # up to the margin for good
        problems += leaving_problem(clear[:leaving], static.resolution_m)
        rest = clear[leaving:]
        if len(rest) and rest.min() < margin:
            i = leaving + int(rest.argmin())
            problems.append(f"footprint at point {i} ({p['x'][i]:.2f}, {p['y'][i]:.2f}) is {clear[i]:.2f} m from "
                            f"the world, less than clearance_margin_m={params.clearance_margin_m}")
    return problems


def leaving_problem(clear: np.ndarray, resolution_m: float) -> list[str]:
    """The points before a path is clearance_margin_m clear for good (its start was nearer): none inside the world,
    none more than a cell nearer than the start (a vehicle stopped close to an obstacle leaves it, never closes in)."""
    if not len(clear):
        return []
    if clear.min() <= 0.0:
        i = int(clear.argmin())
        return [f"footprint at point {i} overlaps the world (clearance {clear[i]:.2f} m)"]
    if clear.min() < clear[0] - resolution_m:
        i = int(clear.argmin())
        return [f"footprint at point {i} is {clear[i]:.2f} m from the world: nearer than the path's start "
                f"({clear[0]:.2f} m, inside clearance_margin_m) while leaving it"]
    return []


def path_length(path: DensePath) -> float:
    return float(np.hypot(np.diff(path.x), np.diff(path.y)).sum()) if len(path.x) > 1 else 0.0


def validation_resolution(vehicle: VehicleProfile) -> float:
    """The raster the contract's footprint check uses: a 16th of the vehicle's width, 5 to 20 cm."""
    return min(max(vehicle.width_m / 16, 0.05), 0.2)


