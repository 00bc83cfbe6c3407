"""The predictive threat's tracker (services/threat/predictive/tracker.py): Kalman steps by hand, gating,
assignment, track birth / confirmation / coasting / deletion, determinism."""

from __future__ import annotations

import pytest

from common.schemas import Obstacle
from services.threat.predictive.tracker import BIG, Axis, TrackerParams, Tracks, assign, step

MS = 1_000_000


def ped(oid: str, x: float, y: float, vx: float = 0.0, vy: float = 0.0) -> Obstacle:
    return Obstacle(id=oid, kind="pedestrian", x=x, y=y, radius_m=0.3, vx=vx, vy=vy)


# -- the Kalman filter, one axis ------------------------------------------------------------


def test_predict_by_hand():
    # p = 0, v = 1, P = diag(1, 1); dt = 2, no process noise: p = 2, pp = 1 + 2*2*0 + 4*1 = 5, pv = 2, vv = 1.
    a = Axis(0.0, 1.0, 1.0, 0.0, 1.0).predict(2.0, 0.0)
    assert (a.p, a.v, a.pp, a.pv, a.vv) == (2.0, 1.0, 5.0, 2.0, 1.0)
    # dt = 1 with white acceleration q = 3: pp = 1 + 0 + 1 + q/3 = 3, pv = 0 + 1 + q/2 = 2.5, vv = 1 + q = 4.
    b = Axis(0.0, 1.0, 1.0, 0.0, 1.0).predict(1.0, 3.0)
    assert (b.p, b.pp, b.pv, b.vv) == (1.0, 3.0, 2.5, 4.0)


def test_update_with_position_by_hand():
    # pp = 3, pv = 1, vv = 2, r = 1: S = 4, K = (3/4, 1/4); innovation 4 - 0 = 4:
    # p = 3, v = 1 + 1 = 2; pp = (1 - 3/4) 3 = 0.75, pv = (1 - 3/4) 1 = 0.25, vv = 2 - 1/4 = 1.75.
    a = Axis(0.0, 1.0, 3.0, 1.0, 2.0).update_position(4.0, 1.0)
    assert (a.p, a.v, a.pp, a.pv, a.vv) == (3.0, 2.0, 0.75, 0.25, 1.75)


def test_update_with_position_and_velocity_by_hand():
    # P = I, R = I: K = I/2, the estimate goes halfway to the measurement, P = I/2.
    a = Axis(0.0, 0.0, 1.0, 0.0, 1.0).update_full(2.0, 4.0, 1.0, 1.0)
    assert (a.p, a.v, a.pp, a.pv, a.vv) == (1.0, 2.0, 0.5, 0.0, 0.5)


def test_a_track_follows_a_walker_and_learns_its_velocity_from_positions_alone():
    params = TrackerParams(measure_velocity=False, meas_sigma_m=0.05)
    tracks = Tracks()
    for i in range(30):
        tracks = step(tracks, [ped("p", 1.2 * i * 0.1, 0.0)], i * 100 * MS, params)
    (tr,) = tracks.tracks
    assert tr.x.v == pytest.approx(1.2, abs=0.01) and tr.y.v == pytest.approx(0.0, abs=1e-9)
    assert tr.x.p == pytest.approx(1.2 * 2.9, abs=0.01)
    assert tr.x.pp < params.meas_sigma_m ** 2  # better than one measurement


# -- assignment ---------------------------------------------------------------------------


def test_assign_finds_the_minimum_total_not_the_nearest_first():
    # Greedy nearest-first takes row 1 - col 0 (0.16) and is left with row 0 - col 1 (2.89): 3.05 in all.
    cost = [[0.36, 2.89], [0.16, 0.49]]
    assert assign(cost) == [0, 1]  # 0.85


def test_assign_leaves_forbidden_pairs_unassigned_and_handles_rectangles():
    assert assign([[BIG, BIG], [1.0, BIG]]) == [-1, 0]
    assert assign([[5.0], [1.0], [3.0]]) == [-1, 0, -1]  # more rows than columns
    assert assign([[2.0, 1.0, 3.0]]) == [1]
    assert assign([]) == []


def test_two_pedestrians_passing_close_keep_their_tracks():
    params = TrackerParams()
    tracks = Tracks()
    # a walks east along y = 0, b west along y = 0.5: they pass at x = 1 at t = 1 s, 0.5 m apart.
    for i in range(21):
        t = i * 0.1
        obs = [ped("a", t, 0.0, 1.0, 0.0), ped("b", 2.0 - t, 0.5, -1.0, 0.0)]
        tracks = step(tracks, obs, i * 100 * MS, params)
    assert [(tr.id, tr.obstacle_id) for tr in tracks.tracks] == [(1, "a"), (2, "b")]
    assert tracks.tracks[0].x.v > 0 > tracks.tracks[1].x.v


# -- gating and the track's life ----------------------------------------------------------


def test_a_measurement_outside_the_gate_starts_a_new_track_and_the_old_one_coasts():
    params = TrackerParams()
    tracks = Tracks()
    for i in range(3):
        tracks = step(tracks, [ped("p", 0.0, 0.0)], i * 100 * MS, params)
    tracks = step(tracks, [ped("p", 5.0, 0.0)], 300 * MS, params)  # a 5 m jump: d^2 ~ 5^2 / 0.02
    assert [(tr.id, tr.stamp_ns, tr.hits) for tr in tracks.tracks] == [(1, 200 * MS, 3), (2, 300 * MS, 1)]


def test_a_confirmed_track_survives_a_dropout_and_takes_its_obstacle_back():
    params = TrackerParams(max_coast_s=0.5)
    tracks = Tracks()
    for i in range(5):
        tracks = step(tracks, [ped("p", 0.1 * i, 0.0, 1.0, 0.0)], i * 100 * MS, params)
    for i in range(5, 9):  # four frames without it: 0.4 s
        tracks = step(tracks, [], i * 100 * MS, params)
        assert [tr.id for tr in tracks.tracks] == [1]
    t = 900 * MS
    tracks = step(tracks, [ped("p", 0.9, 0.0, 1.0, 0.0)], t, params)
    (tr,) = tracks.tracks
    assert (tr.id, tr.stamp_ns, tr.hits) == (1, t, 6)
    assert tr.x.p == pytest.approx(0.9, abs=0.02)


def test_a_track_is_dropped_after_max_coast_and_a_tentative_one_at_its_first_miss():
    params = TrackerParams(max_coast_s=0.3, confirm_hits=2)
    tracks = Tracks()
    tracks = step(tracks, [ped("p", 0.0, 0.0), ped("q", 5.0, 5.0)], 0, params)
    tracks = step(tracks, [ped("p", 0.0, 0.0)], 100 * MS, params)  # q missed while tentative: gone
    assert [(tr.obstacle_id, tr.confirmed(params)) for tr in tracks.tracks] == [("p", True)]
    for i in range(2, 5):
        tracks = step(tracks, [], i * 100 * MS, params)
    assert [tr.id for tr in tracks.tracks] == [1]  # 0.3 s coasting: still there
    tracks = step(tracks, [], 500 * MS, params)
    assert tracks.tracks == ()
    tracks = step(tracks, [ped("p", 0.0, 0.0)], 600 * MS, params)
    assert [tr.id for tr in tracks.tracks] == [3]  # a new track, a new id (ids are never reused)


def test_an_older_message_never_moves_the_tracks_back():
    params = TrackerParams()
    tracks = step(Tracks(), [ped("p", 0.0, 0.0)], 500 * MS, params)
    assert step(tracks, [ped("p", 9.0, 0.0)], 400 * MS, params) is tracks


def test_the_same_messages_give_the_same_tracks():
    params = TrackerParams()

    def run() -> Tracks:
        tracks = Tracks()
        for i in range(15):
            obs = [ped(f"p{j}", 0.3 * j + 0.05 * i, 0.2 * i, 0.5, 2.0) for j in range(4)]
            tracks = step(tracks, obs[i % 2:], i * 100 * MS, params)
        return tracks

    first, second = run(), run()
    assert first == second
    assert [tr.id for tr in first.tracks] == sorted(tr.id for tr in first.tracks)
