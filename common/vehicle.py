"""Vehicle profiles: geometry and actuator limits shared by every service.

One TOML file per platform in `common/vehicles/`. The footprint is a
rectangle in the rear-axle frame: x from -rear_overhang_m to
length_m - rear_overhang_m, y from -width_m/2 to +width_m/2.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import msgspec
from msgspec import Meta

from common.config import load_toml, named_files, resolve_named

PROFILE_DIR = Path(__file__).parent / "vehicles"


class VehicleProfile(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    name: str
    wheelbase_m: Annotated[float, Meta(gt=0.05, le=10.0)]
    length_m: Annotated[float, Meta(gt=0.1, le=30.0)]
    width_m: Annotated[float, Meta(gt=0.1, le=6.0)]
    rear_overhang_m: Annotated[float, Meta(ge=0.0, le=10.0)]
    track_m: Annotated[float, Meta(gt=0.05, le=6.0)]
    max_steer_rad: Annotated[float, Meta(gt=0.0, le=1.2)]
    max_steer_rate_radps: Annotated[float, Meta(gt=0.0, le=5.0)]  # u0 (paper IV-B)
    max_speed_mps: Annotated[float, Meta(gt=0.0, le=30.0)]
    max_reverse_speed_mps: Annotated[float, Meta(ge=0.0, le=10.0)]
    max_accel_mps2: Annotated[float, Meta(gt=0.0, le=10.0)]
    comfort_decel_mps2: Annotated[float, Meta(gt=0.0, le=10.0)]  # |a_smooth|
    hard_decel_mps2: Annotated[float, Meta(gt=0.0, le=15.0)]  # |a_hard|
    steer_lag_s: Annotated[float, Meta(ge=0.0, le=2.0)] = 0.1
    description: str = ""

    def __post_init__(self) -> None:
        if self.rear_overhang_m >= self.length_m:
            raise ValueError(f"rear_overhang_m={self.rear_overhang_m} must be < length_m={self.length_m}")
        if self.track_m > self.width_m:
            raise ValueError(f"track_m={self.track_m} must be <= width_m={self.width_m}")
        if self.hard_decel_mps2 < self.comfort_decel_mps2:
            raise ValueError(
                f"hard_decel_mps2={self.hard_decel_mps2} must be >= comfort_decel_mps2={self.comfort_decel_mps2}"
            )

    @property
    def min_turn_radius_m(self) -> float:
        return self.wheelbase_m / math.tan(self.max_steer_rad)

    @property
    def front_m(self) -> float:
        """Rear axle to front bumper."""
        return self.length_m - self.rear_overhang_m

    def footprint_corners(self) -> list[tuple[float, float]]:
        """Rectangle corners in the rear-axle frame, counter-clockwise."""
        r, f, h = -self.rear_overhang_m, self.front_m, self.width_m / 2
        return [(r, -h), (f, -h), (f, h), (r, h)]


def available() -> list[str]:
    return named_files(PROFILE_DIR)


def load_vehicle(name_or_path: str | Path) -> VehicleProfile:
    """A profile by name (`warehouse_amr`) or by path to a TOML file."""
    return load_toml(resolve_named(name_or_path, PROFILE_DIR, "vehicle profile"), VehicleProfile)
