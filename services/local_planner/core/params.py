"""Planner parameters: every tunable number of the paper, typed and validated.

Three layers, merged then validated once (an error names the field and the
allowed range, and the files that were merged):

1. the mission context (`contexts/<name>.toml`): lookahead, speed planning,
   cost weights, completion thresholds (paper II, V, VII, VIII);
2. the vehicle's planner tuning (`tuning/<vehicle>.toml`, optional):
   `[context]` overrides for every context, `[contexts.<name>]` for one,
   `[optimizer]` overrides (the paper's outdoor vs indoor ranges, Problem
   Statement C);
3. explicit overrides from the caller (tests, benchmarks, scenario files).

Vehicle geometry and actuator limits come from `common.vehicle`.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated

import msgspec
from msgspec import Meta

from common.config import ConfigError, decode_mapping, named_files, resolve_named
from common.vehicle import VehicleProfile, load_vehicle

HERE = Path(__file__).resolve().parent.parent
CONTEXT_DIR = HERE / "contexts"
TUNING_DIR = HERE / "tuning"


def _m(lo: float, hi: float, *, strict_lo: bool = False, desc: str = ""):
    return Meta(gt=lo, le=hi, description=desc) if strict_lo else Meta(ge=lo, le=hi, description=desc)


class ContextParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Mission-context parameters. Units are in the names."""

    name: str
    # II-B lookahead: L = clamp(|v| * t_predict_s * lookahead_factor, min, max)
    t_predict_s: Annotated[float, _m(0.1, 30.0, strict_lo=True)] = 3.0
    lookahead_factor: Annotated[float, _m(0.5, 5.0)] = 1.2
    lookahead_min_m: Annotated[float, _m(0.1, 100.0)] = 1.0
    lookahead_max_m: Annotated[float, _m(0.1, 200.0)] = 10.0
    # II-C forward half-plane of waypoint eligibility (+-135 deg)
    forward_half_angle_rad: Annotated[float, _m(0.1, math.pi)] = 3 * math.pi / 4
    # V speed planning. Effective caps are min(context cap, vehicle limit).
    v_max_mps: Annotated[float, _m(0.01, 30.0)] = 2.0
    v_max_reverse_mps: Annotated[float, _m(0.01, 10.0)] = 0.5
    v_min_mps: Annotated[float, _m(0.0, 5.0)] = 0.2
    curvature_alpha: Annotated[float, _m(0.0, 100.0)] = 2.0  # V-A alpha [m]
    # Steering-settle limit (docs/paper-readings.md, Stage 3): the heading error that bringing the steering to
    # the goal's curvature may leave at the speed planned; smaller is slower into and out of tight turns.
    steer_settle_heading_rad: Annotated[float, _m(0.001, math.pi)] = 0.2
    stop_margin_m: Annotated[float, _m(0.0, 20.0)] = 1.5  # V-B d_margin at the path end
    cusp_margin_m: Annotated[float, _m(0.0, 5.0)] = 0.0  # d_margin at a direction change
    reaction_time_s: Annotated[float, _m(0.0, 5.0)] = 0.5  # V-B T_react
    danger_clearance_m: Annotated[float, _m(0.0, 20.0)] = 1.0  # V-B safety clearance to a danger obstacle
    severity_gain: Annotated[float, _m(0.0, 1.0)] = 0.5  # V-D: v *= 1 - gain * s
    # VII cost weights and the sigmoid threshold distance
    w_goal: Annotated[float, _m(0.0, 100.0)] = 1.0
    w_heading: Annotated[float, _m(0.0, 100.0)] = 0.5
    w_path: Annotated[float, _m(0.0, 100.0)] = 2.0
    w_obs: Annotated[float, _m(0.0, 100.0)] = 1.5
    d_threshold_m: Annotated[float, _m(0.01, 100.0)] = 3.0
    # VIII fuzzy completion breakpoints (left shoulders: full at <= a, none at >= b)
    near_goal_full_m: Annotated[float, _m(0.0, 50.0)] = 1.0
    near_goal_zero_m: Annotated[float, _m(0.0, 50.0)] = 3.0
    very_near_full_m: Annotated[float, _m(0.0, 10.0)] = 0.1
    very_near_zero_m: Annotated[float, _m(0.0, 10.0)] = 0.2
    stopped_full_mps: Annotated[float, _m(0.0, 2.0)] = 0.05
    stopped_zero_mps: Annotated[float, _m(0.0, 2.0)] = 0.2
    progress_zero: Annotated[float, _m(0.0, 1.0)] = 0.8  # right shoulder: none at <= this
    progress_full: Annotated[float, _m(0.0, 1.0)] = 0.95  # full at >= this
    completion_threshold: Annotated[float, _m(0.0, 1.0, strict_lo=True)] = 0.5
    # XII-D direction switching at a cusp (hysteresis)
    cusp_tolerance_m: Annotated[float, _m(0.01, 10.0)] = 0.5
    direction_stop_speed_mps: Annotated[float, _m(0.0, 1.0)] = 0.05
    direction_hysteresis_cycles: Annotated[int, Meta(ge=1, le=100)] = 5
    # A cusp is taken only with the body heading this close to the cusp's too (docs/paper-readings.md, XII-D):
    # a new segment started across its heading cannot be tracked (a chord-cut arc left an AMR 0.9 rad off).
    cusp_heading_tolerance_rad: Annotated[float, _m(0.01, math.pi)] = 0.2
    # Before moving off at the start of a segment (route start, after a cusp) the vehicle steers at rest to
    # the segment's curvature until within this, when the plant can steer at standstill (`steer_at_rest`).
    steer_rest_tolerance_rad: Annotated[float, _m(0.001, 1.0)] = 0.03
    steer_at_rest: bool = True
    reverse_steer_rate_factor: Annotated[float, _m(0.0, 1.0, strict_lo=True)] = 0.5
    # The route corridor (docs/paper-readings.md, "Blocked routes and the corridor"): a candidate whose rollout
    # strays farther than this from the reference over the prediction horizon is infeasible, and a route point
    # with no free lateral offset within it blocks the route. Wide enough to get round an obstacle where the
    # context allows it: about the vehicle's width indoors, a few metres in the open.
    corridor_half_width_m: Annotated[float, _m(0.05, 50.0)] = 3.0
    # VI-B: the body the sweep reads is grown by this on every side (docs/paper-readings.md, Stage 6): the hard
    # cut tests cells, and a body edge between a wall's cell centres, or a localization error, can let the
    # true body touch what the tile shows as just below 1.0. It also closes tight gaps: a deployment's choice.
    footprint_padding_m: Annotated[float, _m(0.0, 1.0)] = 0.0

    def __post_init__(self) -> None:
        pairs = [
            ("lookahead_min_m", "lookahead_max_m"),
            ("near_goal_full_m", "near_goal_zero_m"),
            ("very_near_full_m", "very_near_zero_m"),
            ("stopped_full_mps", "stopped_zero_mps"),
            ("progress_zero", "progress_full"),
        ]
        for lo, hi in pairs:
            a, b = getattr(self, lo), getattr(self, hi)
            equal_ok = lo == "lookahead_min_m"  # a fixed lookahead is allowed
            if a > b or (not equal_ok and a == b):
                raise ValueError(f"{lo}={a} must be {'<=' if equal_ok else '<'} {hi}={b}")


class OptimizerParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Sampling and rollout parameters (paper IV, VI)."""

    n_candidates: Annotated[int, Meta(ge=1, le=4096)] = 25  # N_c
    dt_s: Annotated[float, _m(0.005, 1.0)] = 0.1  # rollout step
    max_steps: Annotated[int, Meta(ge=1, le=5000)] = 200  # cap when the arc never reaches L
    u_min_radps: Annotated[float, _m(0.0, 5.0)] = 0.02  # IV-B floor of the proximity bound
    prox_taper_m: Annotated[float, _m(0.01, 50.0)] = 1.0  # IV-B the "1.0 m" of u_prox
    shaping_eps: Annotated[float, _m(1e-12, 1.0, strict_lo=True)] = 1e-6  # IV-C epsilon
    peak_threshold: Annotated[float, _m(0.0, 1.0)] = 0.5  # VI-D peak vs mean obstacle cost
    stop_points: Annotated[int, Meta(ge=1, le=1000)] = 10  # length of a stop trajectory
    sdf_shortcut: bool = True  # exact free-window skip of the footprint sweep


class PlannerParams(msgspec.Struct, frozen=True):
    vehicle: VehicleProfile
    context: ContextParams
    optimizer: OptimizerParams = OptimizerParams()

    # Derived limits (definitions, not clamping: a context cap above the
    # vehicle's limit means "as fast as the vehicle allows").
    @property
    def v_cap_forward(self) -> float:
        return min(self.context.v_max_mps, self.vehicle.max_speed_mps)

    @property
    def v_cap_reverse(self) -> float:
        return min(self.context.v_max_reverse_mps, self.vehicle.max_reverse_speed_mps)


def _read(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def available_contexts() -> list[str]:
    return named_files(CONTEXT_DIR)


def load_params(
    vehicle: str | VehicleProfile,
    context: str = "open_area_following",
    *,
    context_overrides: dict | None = None,
    optimizer_overrides: dict | None = None,
) -> PlannerParams:
    """Merge context file, vehicle tuning and overrides; validate once."""
    profile = vehicle if isinstance(vehicle, VehicleProfile) else load_vehicle(vehicle)
    ctx_path = resolve_named(context, CONTEXT_DIR, "mission context")
    sources = [str(ctx_path)]
    ctx = _read(ctx_path)
    opt: dict = {}
    tuning_path = TUNING_DIR / f"{profile.name}.toml"
    if tuning_path.exists():
        sources.append(str(tuning_path))
        tuning = _read(tuning_path)
        unknown = set(tuning) - {"context", "contexts", "optimizer"}
        if unknown:
            raise ConfigError(f"{tuning_path}: unknown tables {sorted(unknown)}; allowed: context, contexts, optimizer")
        ctx.update(tuning.get("context", {}))
        ctx.update(tuning.get("contexts", {}).get(context, {}))
        opt.update(tuning.get("optimizer", {}))
    ctx.update(context_overrides or {})
    opt.update(optimizer_overrides or {})
    where = " + ".join(sources)
    return PlannerParams(
        vehicle=profile,
        context=decode_mapping(ctx, ContextParams, f"{where} [context]"),
        optimizer=decode_mapping(opt, OptimizerParams, f"{where} [optimizer]"),
    )
