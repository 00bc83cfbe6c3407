"""The predictive threat's learned motion model (services/threat/predictive/motion.py, train.py): it beats
constant velocity on held-out tracks (ADE and FDE over 0.25 .. 1.5 s), training is reproducible to the byte
(the shipped file from the shipped recording), and a model file that changed is refused."""

from __future__ import annotations

import hashlib
import shutil

import msgspec
import numpy as np
import pytest

from common.config import ConfigError
from common.scenario import load_scenario
from common.schemas import Header
from services.threat import registry
from services.threat.core import ThreatParams
from services.threat.predictive import datagen, motion, train
from services.threat.predictive.motion import MotionModel
from services.threat.predictive.tracker import Axis, Track

SHIPPED_DATA = motion.SHIPPED.parent / "threat-motion-data.mcap"


@pytest.fixture(scope="module")
def small_sets(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("motion")
    fit = datagen.generate(tmp / "fit.mcap", episodes=12, seed=101)
    held = datagen.generate(tmp / "held.mcap", episodes=8, seed=202)  # other seeds: other actors, other motions
    return fit, held


def test_the_model_beats_constant_velocity_on_held_out_tracks(small_sets):
    fit, held = small_sets
    model, _ = train.train([fit])
    scores = train.score(model, train.collect([held], model.horizons_s))
    every = scores["all"]
    assert every.n > 1000 and every.learned > 0.05 * every.n
    # ADE: mean displacement error over the six horizons; FDE: at 1.5 s (m); the same tracks, the same targets,
    # every held-out sample (where the model falls back, both are constant velocity). At least 3 % better.
    assert every.ade_model < 0.97 * every.ade_cv
    assert every.fde_model < 0.97 * every.fde_cv
    for kind in ("pedestrian", "vehicle"):
        assert scores[kind].ade_model < scores[kind].ade_cv and scores[kind].fde_model < scores[kind].fde_cv


def test_training_is_reproducible_to_the_byte_whatever_the_file_is_called(small_sets, tmp_path):
    fit, _ = small_sets
    renamed = tmp_path / "another-name.mcap"
    shutil.copyfile(fit, renamed)
    first, _ = train.train([fit])
    second, _ = train.train([renamed])
    assert first.to_bytes() == second.to_bytes()


def test_the_shipped_model_is_what_training_on_the_shipped_recording_gives():
    model, _ = train.train([SHIPPED_DATA])
    assert hashlib.sha256(model.to_bytes()).hexdigest() == hashlib.sha256(motion.SHIPPED.read_bytes()).hexdigest()
    assert motion.SHIPPED.stat().st_size <= 1024 * 1024


def test_the_uncertainty_is_the_held_out_error_per_unit_speed():
    # sqrt((0.3^2 + 0.4^2 + 0.0^2) / (1^2 + 2^2 + 0^2)) = sqrt(0.25 / 5): the least-squares rate of e^2 = (r s)^2
    assert train._rate([0.3, 0.4, 0.0], [1.0, 2.0, 0.0]) == pytest.approx(0.05 ** 0.5)
    assert train._rate([], []) == 0.0
    model = MotionModel.load(motion.SHIPPED)
    walking, standing = model.predict(decelerating(1.2, 0.0)), model.predict(decelerating(0.0, 0.0))
    assert walking.sigma == pytest.approx(np.concatenate([[0.0], model.sigma_rate_cv[0] * 1.2]))
    assert np.all(standing.sigma == 0.0)  # standing still: no heading, no growth


def decelerating(speed: float, decel: float) -> Track:
    """A pedestrian walking north that has braked at `decel` for the last second (10 Hz history)."""
    history = tuple((int(i * 1e8), 0.0, speed + decel * (1.0 - i * 0.1)) for i in range(11))
    return Track(id=1, obstacle_id="p", kind="pedestrian", radius_m=0.3, x=Axis(0.0, 0.0, 0.01, 0.0, 0.01),
                 y=Axis(0.0, speed, 0.01, 0.0, 0.01), stamp_ns=int(1e9), hits=11, born_ns=0, history=history)


def test_a_braking_pedestrian_is_predicted_to_stop_short_of_constant_velocity():
    model = MotionModel.load(motion.SHIPPED)
    pred = model.predict(decelerating(speed=0.8, decel=1.0))  # stops in 0.8 s, 0.32 m on
    assert pred.learned
    assert pred.dy[-1] < 0.6 * 0.8 * 1.5  # well short of CV's 1.2 m at 1.5 s
    assert abs(pred.dx[-1]) < 0.1
    steady = model.predict(decelerating(speed=1.2, decel=0.0))
    assert not steady.learned and steady.dy[-1] == pytest.approx(1.8)  # no cue: constant velocity


def test_a_model_file_that_changed_is_refused_when_a_recording_is_rebuilt(tmp_path):
    scenario = load_scenario("construction_pedestrian")
    model = registry.from_scenario("predictive", scenario)
    cfg = registry.config_msg(model, Header(vehicle="v", seq=0, stamp_ns=0))
    assert cfg.model_sha256 == hashlib.sha256(motion.SHIPPED.read_bytes()).hexdigest()
    assert registry.from_config(cfg, scenario).model_sha256 == cfg.model_sha256
    # The same parameters, but the model file on disk is another one: refused by name.
    shipped = MotionModel.load(motion.SHIPPED)
    changed = dict(shipped.arrays, weights=shipped.weights + 1e-6)
    other = tmp_path / "other.npz"
    other.write_bytes(MotionModel(changed).to_bytes())
    params = msgspec.to_builtins(ThreatParams(model={"model_file": str(other)}))
    with pytest.raises(ConfigError, match="predictive.*hashes"):
        registry.from_config(msgspec.structs.replace(cfg, params=params), scenario)


def test_a_missing_or_foreign_model_file_fails_at_build_naming_the_field(tmp_path):
    scenario = load_scenario("construction_pedestrian")
    with pytest.raises(ConfigError, match="model_file.*no such file"):
        registry.from_scenario("predictive", scenario, ThreatParams(model={"model_file": str(tmp_path / "x.npz")}))
    junk = tmp_path / "junk.npz"
    np.savez(junk, weights=np.zeros(3))
    with pytest.raises(ConfigError, match="model_file.*not a threat motion model"):
        registry.from_scenario("predictive", scenario, ThreatParams(model={"model_file": str(junk)}))
    with pytest.raises(ConfigError, match="frames"):
        registry.from_scenario("predictive", scenario, ThreatParams(model={"frames": 99}))
