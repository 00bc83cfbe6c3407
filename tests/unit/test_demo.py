"""The demo's summary: deviation, clearance, collisions and e-brake edges, hand-computed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from common.schemas import EmergencyBrake, GlobalPath, GroundTruth, Header
from deploy.demo import RunSummary, polyline_distance, rising_edges, summarize


def header(stamp_ns: int, seq: int = 0) -> Header:
    return Header(vehicle="amr1", seq=seq, stamp_ns=stamp_ns)


def truth(stamp_ns, x, y, clearance=2.0, collision=False, distance=0.0) -> GroundTruth:
    return GroundTruth(
        header=header(stamp_ns), x=x, y=y, psi=0.0, v=1.0, delta=0.0,
        collision=collision, min_clearance_m=clearance, distance_travelled_m=distance,
    )


def line_path(stamp_ns, y, revision) -> GlobalPath:
    """A straight path from (0, y) to (10, y) in 1 m steps."""
    n = 11
    return GlobalPath(
        header=header(stamp_ns), route_id="r", revision=revision,
        x=[float(i) for i in range(n)], y=[y] * n, psi=[0.0] * n, v_max=[1.0] * n,
        kappa=[0.0] * n, direction=[1] * n, segment_id=[0] * n,
    )


def ebrake(stamp_ns, active) -> EmergencyBrake:
    return EmergencyBrake(header=header(stamp_ns), active=active)


def test_polyline_distance_to_segments_and_end_points():
    d = polyline_distance(np.array([1.0, 5.0, 12.0, -3.0]), np.array([0.3, -0.4, 0.0, 4.0]), [0, 10], [0, 0])
    assert d == pytest.approx([0.3, 0.4, 2.0, 5.0])


def test_polyline_distance_of_a_corner_takes_the_nearest_segment():
    # L-shaped path (0,0) -> (4,0) -> (4,4); (3, 1) is 1 m from both legs, (5, 2) 1 m from the second.
    d = polyline_distance(np.array([3.0, 5.0, 2.0]), np.array([1.0, 2.0, -2.0]), [0, 4, 4], [0, 0, 4])
    assert d == pytest.approx([1.0, 1.0, 2.0])


def test_polyline_distance_of_a_single_point_path():
    assert polyline_distance(np.array([3.0]), np.array([4.0]), [0.0], [0.0]) == pytest.approx([5.0])


def test_rising_edges_count_onsets_not_heartbeats():
    assert rising_edges([]) == 0
    assert rising_edges([True, True, False, True, False, False]) == 2


def test_summary_measures_each_sample_against_the_path_of_its_time():
    gt = [
        truth(50, 0.0, 5.0, clearance=3.0),  # before any path: not measured
        truth(100, 1.0, 0.3, clearance=1.5, distance=1.0),
        truth(150, 2.0, -0.4, clearance=0.7, collision=True, distance=2.0),
        truth(200, 12.0, 0.0, clearance=1.1, collision=True, distance=12.0),  # 2 m past the end point
        truth(250, 11.0, 0.0, clearance=1.2, distance=13.0),
        truth(300, 5.0, 0.0, clearance=2.5, collision=True, distance=20.0),  # the replanned path is at y = 1
    ]
    paths = [line_path(280, 1.0, revision=2), line_path(100, 0.0, revision=1)]  # arrival order does not matter
    brakes = [ebrake(30, True), ebrake(10, True), ebrake(20, True), ebrake(40, False), ebrake(50, True)]
    s = summarize("completed", 42.0, list(reversed(gt)), paths, brakes, completion_score=0.8)
    deviations = [0.3, 0.4, 2.0, 1.0, 1.0]
    assert s.rms_deviation_m == pytest.approx(math.sqrt(sum(d * d for d in deviations) / 5))
    assert s.max_deviation_m == pytest.approx(2.0)
    assert s.min_clearance_m == pytest.approx(0.7)
    assert s.collisions == 2  # samples 150-200 are one collision, 300 another
    assert s.ebrake_events == 2  # stamps 10-30 are one event (heartbeats), 50 another
    assert s.distance_m == 20.0
    assert (s.outcome, s.time_s, s.completion_score) == ("completed", 42.0, 0.8)
    assert not s.ok  # collided


def test_summary_without_samples_reports_none_not_zero():
    s = summarize("timeout", 5.0, [], [], [], None, reason="no COMPLETED within 5 s")
    assert s == RunSummary(
        outcome="timeout", time_s=5.0, distance_m=0.0, rms_deviation_m=None, max_deviation_m=None,
        min_clearance_m=None, collisions=0, completion_score=None, ebrake_events=0,
        reason="no COMPLETED within 5 s",
    )
    assert not s.ok


def test_ok_needs_completion_no_collision_and_no_crash():
    gt = [truth(100, 1.0, 0.0)]
    path = [line_path(100, 0.0, 1)]
    assert summarize("completed", 1.0, gt, path, [], 0.9).ok
    assert not summarize("completed", 1.0, gt, path, [], 0.9, crashed=["threat"]).ok
    assert not summarize("failed", 1.0, gt, path, [], 0.9).ok
