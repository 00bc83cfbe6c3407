"""Scripted actors beyond one constant speed (services/vehicle_sim/actors.py): per-leg speeds, smooth
acceleration and braking, stops with a pause; positions computed by hand; bad fields refused at load."""

import math
from pathlib import Path

import pytest

from common.config import ConfigError
from common.scenario import Actor, ActorStop, load_scenario
from services.vehicle_sim.actors import ActorTrack


def track(**over) -> ActorTrack:
    base = dict(id="p", kind="pedestrian", radius_m=0.3, path=[(0.0, 0.0), (4.0, 0.0), (10.0, 0.0)], speed_mps=1.0)
    base.update(over)
    return ActorTrack(Actor(**base), jitter_s=0.0)  # released at 0 (start_time_s 0, no jitter)


def at(t: ActorTrack, now_s: float) -> tuple[float, float, float, float]:
    p = t.pose(now_s)
    return p.x, p.y, p.vx, p.vy


def test_the_original_script_is_one_constant_speed_to_the_end():
    t = track(path=[(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)], speed_mps=2.0)
    assert len(t.profile.phases) == 1  # one cruise over both legs: the same arithmetic as before
    assert at(t, 1.0) == (2.0, 0.0, 2.0, 0.0)
    assert at(t, 3.0) == (4.0, 2.0, 0.0, 2.0)
    assert at(t, 3.5) == (4.0, 3.0, 0.0, 0.0)  # 7 m done at 3.5 s: at rest at the end


def test_a_speed_per_leg_changes_at_once_without_rates():
    t = track(path=[(0.0, 0.0), (2.0, 0.0), (2.0, 3.0)], speeds_mps=[1.0, 3.0])
    assert at(t, 1.0) == pytest.approx((1.0, 0.0, 1.0, 0.0))
    assert at(t, 2.5) == pytest.approx((2.0, 1.5, 0.0, 3.0))  # leg 1 from t = 2 s at 3 m/s
    assert at(t, 3.0) == pytest.approx((2.0, 3.0, 0.0, 0.0))


def test_acceleration_speed_change_and_a_smooth_stop_at_the_end():
    # Leg 0 (4 m) at 1 m/s, leg 1 (6 m) at 2 m/s; up at 1 m/s^2, down at 2 m/s^2.
    # Rest -> 1 m/s over 0.5 m (1 s); cruise 3.5 m (3.5 s); 1 -> 2 m/s over 1.5 m (1 s, t = 4.5..5.5);
    # cruise 3.5 m (1.75 s, to t = 7.25); 2 -> 0 over the last 1 m (1 s): at rest at 10 m at t = 8.25 s.
    t = track(speeds_mps=[1.0, 2.0], accel_mps2=1.0, decel_mps2=2.0)
    assert at(t, 0.5) == pytest.approx((0.125, 0.0, 0.5, 0.0))  # 1/2 a t^2
    assert at(t, 2.0) == pytest.approx((1.5, 0.0, 1.0, 0.0))
    assert at(t, 5.0) == pytest.approx((4.625, 0.0, 1.5, 0.0))  # 4 + 1 * 0.5 + 0.5 * 0.25
    assert at(t, 7.75) == pytest.approx((9.75, 0.0, 1.0, 0.0))  # 0.5 s before the stop: 10 - 0.5 * 2 * 0.25
    assert at(t, 8.25) == pytest.approx((10.0, 0.0, 0.0, 0.0))
    assert at(t, 20.0) == (10.0, 0.0, 0.0, 0.0)
    assert t.profile.duration_s == pytest.approx(8.25)


def test_braking_ahead_of_a_slower_leg_reaches_its_speed_where_it_begins():
    # 3 m/s then 1 m/s, down at 2 m/s^2: the drop takes (9 - 1) / 4 = 2 m, from 4 m to 6 m, in 1 s.
    t = track(path=[(0.0, 0.0), (6.0, 0.0), (10.0, 0.0)], speeds_mps=[3.0, 1.0], decel_mps2=2.0)
    assert at(t, 4.0 / 3.0) == pytest.approx((4.0, 0.0, 3.0, 0.0))
    assert at(t, 4.0 / 3.0 + 0.5) == pytest.approx((4.0 + 1.5 - 0.25, 0.0, 2.0, 0.0))
    assert at(t, 4.0 / 3.0 + 1.0) == pytest.approx((6.0, 0.0, 1.0, 0.0))
    assert at(t, 4.0 / 3.0 + 3.0) == pytest.approx((8.0, 0.0, 1.0, 0.0))


def test_a_short_leg_rises_and_falls_without_reaching_its_speed():
    # 1 m at up to 2 m/s, up and down at 1 m/s^2: peak 1 m/s half way at 1 s, at rest at the end at 2 s.
    t = track(path=[(0.0, 0.0), (1.0, 0.0)], speed_mps=2.0, accel_mps2=1.0, decel_mps2=1.0)
    assert at(t, 1.0) == pytest.approx((0.5, 0.0, 1.0, 0.0))
    assert at(t, 1.5) == pytest.approx((0.875, 0.0, 0.5, 0.0))
    assert at(t, 2.0) == pytest.approx((1.0, 0.0, 0.0, 0.0))


def test_a_stop_with_a_pause_then_it_goes_on():
    # To (4, 0) at 1 m/s braking at 1 m/s^2 over its last 0.5 m (3.5..4.5 s), 2 s there, on north at once.
    t = track(path=[(0.0, 0.0), (4.0, 0.0), (4.0, 4.0)], decel_mps2=1.0, stops=[ActorStop(at=1, pause_s=2.0)])
    assert at(t, 4.0) == pytest.approx((3.875, 0.0, 0.5, 0.0))
    assert at(t, 4.5) == pytest.approx((4.0, 0.0, 0.0, 0.0))
    assert at(t, 6.0) == pytest.approx((4.0, 0.0, 0.0, 0.0))  # pausing until 6.5 s
    assert at(t, 7.0) == pytest.approx((4.0, 0.5, 0.0, 1.0))
    assert at(t, 10.5) == pytest.approx((4.0, 3.875, 0.0, 0.5))
    assert at(t, 11.0) == pytest.approx((4.0, 4.0, 0.0, 0.0))


def test_time_held_for_a_stopped_vehicle_delays_the_whole_script():
    t = track(decel_mps2=1.0, stops=[ActorStop(at=1, pause_s=2.0)])
    t.hold(1.5)
    assert at(t, 5.5) == pytest.approx((3.875, 0.0, 0.5, 0.0))  # where it was at 4.0 s unheld


def test_per_leg_speeds_on_a_loop_repeat_each_lap():
    # Square of 2 m sides, legs at 1, 2, 1, 2 m/s: a lap is 6 s.
    t = track(path=[(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)], loop=True, speeds_mps=[1.0, 2.0, 1.0, 2.0])
    assert at(t, 2.5) == pytest.approx((2.0, 1.0, 0.0, 2.0))
    assert at(t, 8.5) == pytest.approx((2.0, 1.0, 0.0, 2.0))


def test_actors_are_deterministic():
    a = dict(speeds_mps=[1.3, 1.7], accel_mps2=0.8, decel_mps2=1.4, stops=[ActorStop(at=1, pause_s=0.7)])
    one, two = track(**a), track(**a)
    assert [one.pose(k * 0.02) for k in range(600)] == [two.pose(k * 0.02) for k in range(600)]


SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "construction_pedestrian.toml"


def load_with(tmp_path: Path, fields: str, path: str = "[[26.0, -1.9], [26.0, 0.0], [26.0, 5.0]]"):
    text = SCENARIO.read_text().replace("path = [[26.0, -1.9], [26.0, 5.0]]", f"path = {path}\n{fields}")
    assert text != SCENARIO.read_text()
    (tmp_path / "s.toml").write_text(text)
    return load_scenario(tmp_path / "s.toml")


@pytest.mark.parametrize("fields, message", [
    ("speeds_mps = [1.0, 0.0]", "Expected `float` > 0.0 - at `$.actors[0].speeds_mps[1]`"),
    ("speeds_mps = [1.0, 31.0]", "Expected `float` <= 30.0 - at `$.actors[0].speeds_mps[1]`"),
    ("speeds_mps = [1.0]", "speeds_mps has 1 entries, the path has 2 legs (one speed per leg)"),
    ("accel_mps2 = 25.0", "Expected `float` <= 20.0 - at `$.actors[0].accel_mps2`"),
    ("decel_mps2 = -1.0", "Expected `float` > 0.0 - at `$.actors[0].decel_mps2`"),
    ("stops = [{ at = 2 }]", "stops[0].at = 2 out of range: an inner path point after the previous stop, 1..1"),
    ("stops = [{ at = 1, pause_s = -1.0 }]", "Expected `float` >= 0.0 - at `$.actors[0].stops[0].pause_s`"),
    ("stops = [{ at = 1, wait = 1.0 }]", "unknown field `wait`"),
    ("loop = true\ndecel_mps2 = 1.0", "accel_mps2, decel_mps2 and stops are not allowed with loop = true"),
])
def test_bad_motion_fields_fail_at_load_naming_the_field_and_range(tmp_path, fields, message):
    with pytest.raises(ConfigError) as err:
        load_with(tmp_path, fields)
    assert message in str(err.value)


def test_good_motion_fields_load(tmp_path):
    sc = load_with(tmp_path, "speeds_mps = [1.0, 1.6]\naccel_mps2 = 1.0\ndecel_mps2 = 1.5\n"
                             "stops = [{ at = 1, pause_s = 2.0 }]")
    (actor,) = sc.actors
    assert actor.speeds_mps == [1.0, 1.6] and actor.stops == [ActorStop(at=1, pause_s=2.0)]
    # 1.9 m: up 1 s (0.5 m), down 2/3 s (1/3 m), cruise 1.0667 s; 2 s pause; 5 m: up 1.6 s (1.28 m),
    # down 1.0667 s (0.8533 m), cruise 2.8667 m at 1.6 m/s = 1.7917 s.
    expected = 1.0 + 2.0 / 3.0 + (1.9 - 0.5 - 1.0 / 3.0) + 2.0 + 1.6 + 1.6 / 1.5 + (5.0 - 1.28 - 2.56 / 3.0) / 1.6
    assert math.isclose(ActorTrack(actor, 0.0).profile.duration_s, expected)
