"""Planner parameters: loading, merging, and validation errors that name the field and range."""

import pytest

from common.config import ConfigError
from common.vehicle import available
from services.local_planner.core.params import available_contexts, load_params

VEHICLES = ["golf_cart", "parking_robot", "tractor", "utility_truck", "warehouse_amr"]
CONTEXTS = ["open_area_following", "precision_arrival", "reverse_docking"]


def test_shipped_profiles_and_contexts():
    assert set(VEHICLES) <= set(available())
    assert available_contexts() == CONTEXTS


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("context", CONTEXTS)
def test_every_vehicle_and_context_loads(vehicle, context):
    p = load_params(vehicle, context)
    assert p.context.name == context
    assert p.vehicle.name == vehicle
    assert p.context.lookahead_min_m <= p.context.lookahead_max_m


def test_paper_outdoor_and_indoor_ranges():
    # Problem Statement C: lookahead 5-15 m outdoor, 1-5 m indoor; u0 0.2-0.4 vs 0.3-0.8 rad/s.
    tractor = load_params("tractor")
    assert (tractor.context.lookahead_min_m, tractor.context.lookahead_max_m) == (5.0, 15.0)
    assert 0.2 <= tractor.vehicle.max_steer_rate_radps <= 0.4
    amr = load_params("warehouse_amr")
    assert 1.0 <= amr.context.lookahead_min_m <= amr.context.lookahead_max_m <= 5.0
    assert 0.3 <= amr.vehicle.max_steer_rate_radps <= 0.8
    assert 0.3 <= amr.v_cap_forward <= 1.5


def test_tuning_file_then_overrides():
    # warehouse_amr tuning sets lookahead_max_m = 3.0 over the context's 10.0; an override wins over both.
    assert load_params("warehouse_amr").context.lookahead_max_m == 3.0
    p = load_params("warehouse_amr", context_overrides={"lookahead_max_m": 4.0},
                    optimizer_overrides={"n_candidates": 7, "sdf_shortcut": False})
    assert p.context.lookahead_max_m == 4.0
    assert (p.optimizer.n_candidates, p.optimizer.sdf_shortcut) == (7, False)
    # tractor tuning has an [optimizer] table.
    assert load_params("tractor").optimizer.max_steps == 250


def test_effective_speed_caps():
    # warehouse_amr: context 1.0 (tuning) vs vehicle 1.2 forward; context 0.8 vs vehicle 0.4 reverse.
    p = load_params("warehouse_amr")
    assert (p.v_cap_forward, p.v_cap_reverse) == (1.0, 0.4)


@pytest.mark.parametrize(
    ("optimizer", "context", "words"),
    [
        ({"n_candidates": 0}, {}, ["n_candidates", ">= 1"]),
        ({"n_candidates": 5000}, {}, ["n_candidates", "<= 4096"]),
        ({"dt_s": 2.0}, {}, ["dt_s", "<= 1.0"]),
        ({"peak_threshold": -0.1}, {}, ["peak_threshold", ">= 0.0"]),
        ({"n_candidates": 2.5}, {}, ["n_candidates", "int"]),
        ({}, {"t_predict_s": 0.1}, ["t_predict_s", "> 0.1"]),
        ({}, {"w_goal": -1.0}, ["w_goal", ">= 0.0"]),
        ({}, {"direction_hysteresis_cycles": 0}, ["direction_hysteresis_cycles", ">= 1"]),
        ({}, {"lookahead_min_m": 5.0, "lookahead_max_m": 2.0}, ["lookahead_min_m", "lookahead_max_m", "<="]),
        ({}, {"near_goal_full_m": 3.0, "near_goal_zero_m": 3.0}, ["near_goal_full_m", "near_goal_zero_m", "<"]),
        ({}, {"progress_zero": 0.96}, ["progress_zero", "progress_full"]),
        ({}, {"bogus_m": 1.0}, ["bogus_m"]),
    ],
)
def test_validation_error_names_the_field_and_range(optimizer, context, words):
    with pytest.raises(ConfigError) as err:
        load_params("warehouse_amr", context_overrides=context, optimizer_overrides=optimizer)
    for w in words:
        assert w in str(err.value)
    assert "open_area_following.toml" in str(err.value)  # and the files merged


def test_a_fixed_lookahead_is_allowed():
    p = load_params("warehouse_amr", context_overrides={"lookahead_min_m": 2.0, "lookahead_max_m": 2.0})
    assert p.context.lookahead_min_m == p.context.lookahead_max_m == 2.0


def test_unknown_vehicle_and_context():
    with pytest.raises(ConfigError, match="known"):
        load_params("hovercraft")
    with pytest.raises(ConfigError, match="open_area_following"):
        load_params("warehouse_amr", "moon_landing")


@pytest.mark.parametrize("vehicle", VEHICLES)
@pytest.mark.parametrize("context", CONTEXTS)
def test_the_stopping_point_is_inside_the_completion_zone(vehicle, context):
    """The vehicle stops about stop_margin_m short of the goal (V-B); there, stopped, rule 1 must fire:
    nearGoal(stop_margin) >= the completion threshold, else the mission never completes (VIII-A)."""
    c = load_params(vehicle, context).context
    d, full, zero = c.stop_margin_m, c.near_goal_full_m, c.near_goal_zero_m
    near = 1.0 if d <= full else max(0.0, (zero - d) / (zero - full))  # the left shoulder, by hand
    assert near >= c.completion_threshold, (d, full, zero)
