"""Stage 7: progress metric and the three-rule Mamdani completion detector (paper VIII).

Membership breakpoints are per mission context (docs/paper-readings.md,
Stage 7: which defaults follow the paper's text). passedGoal needs both the final waypoint and the
lookahead goal behind the vehicle (the paper's double confirmation), the
vehicle on the final direction segment (a cusp is not the goal), and the
route covered (progress >= progress_full): mid-route, a vehicle that swung
wide in a U-turn can have both points behind it without having arrived.
"""

from __future__ import annotations

import math

import msgspec


def left_shoulder(x: float, full_at: float, zero_at: float) -> float:
    """1 for x <= full_at, 0 for x >= zero_at, linear between."""
    if x <= full_at:
        return 1.0
    if x >= zero_at:
        return 0.0
    return (zero_at - x) / (zero_at - full_at)


def right_shoulder(x: float, zero_at: float, full_at: float) -> float:
    """0 for x <= zero_at, 1 for x >= full_at, linear between."""
    if x <= zero_at:
        return 0.0
    if x >= full_at:
        return 1.0
    return (x - zero_at) / (full_at - zero_at)


def progress_metric(previous: float, d_remaining: float, d_total: float, i_nearest: int, n_path: int) -> float:
    """rho_track = max(1 - d_rem / d_total, i_nearest / N_path), never below the previous value."""
    arc_part = 1.0 - d_remaining / d_total if d_total > 0.0 else 1.0
    return max(previous, arc_part, i_nearest / n_path)


def is_behind(px: float, py: float, x: float, y: float, travel_heading: float) -> bool:
    """The point projects behind the vehicle along its direction of travel."""
    return (px - x) * math.cos(travel_heading) + (py - y) * math.sin(travel_heading) < 0.0


class CompletionResult(msgspec.Struct, frozen=True):
    score: float
    rule_stopped_near: float  # R1 = min(nearGoal, stopped)
    rule_passed_goal: float  # R2 = passedGoal
    rule_very_near: float  # R3 = min(veryNearGoal, highProgress)
    near_goal: float
    very_near_goal: float
    stopped: float
    high_progress: float
    passed_goal: bool
    completed: bool


def evaluate_completion(d_goal: float, speed: float, progress: float, passed_goal: bool, ctx) -> CompletionResult:
    near = left_shoulder(d_goal, ctx.near_goal_full_m, ctx.near_goal_zero_m)
    very_near = left_shoulder(d_goal, ctx.very_near_full_m, ctx.very_near_zero_m)
    stopped = left_shoulder(abs(speed), ctx.stopped_full_mps, ctx.stopped_zero_mps)
    high = right_shoulder(progress, ctx.progress_zero, ctx.progress_full)
    r1 = min(near, stopped)
    r2 = 1.0 if passed_goal else 0.0
    r3 = min(very_near, high)
    score = max(r1, r2, r3)
    return CompletionResult(score, r1, r2, r3, near, very_near, stopped, high, passed_goal,
                            score >= ctx.completion_threshold)
