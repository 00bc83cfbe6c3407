"""Threat implementations by name (services/threat/registry.py): the shipped ones, a third party's through the
entry-point group, run in the lockstep evaluator unchanged; a recorded ThreatConfig rebuilds the same model."""

from __future__ import annotations


import msgspec
import numpy as np
import pytest

from benchmarks.closed_loop import ClosedLoop
from common.clock import Stamper
from common.config import ConfigError
from common.scenario import load_scenario
from common.schemas import Header, Obstacle, VehicleState
from services.threat import registry
from services.threat.core import ThreatParams
from services.threat.node import ThreatNode
from tests.plugins import installed

PLUGIN = '''
"""A third party's threat: the baseline's decisions, every tile a little more cautious (a test plugin)."""
import numpy as np

from services.threat.core import ThreatCore

NAME = "cautious"
VERSION = "0.1"
ModelParams = None
BUILT = []


class Cautious(ThreatCore):
    version = VERSION

    def sdf(self, mstate, state, obstacles, now_ns):
        tile = super().sdf(mstate, state, obstacles, now_ns)
        return np.maximum(tile, np.float32(0.01))


def build(static, vehicle, spec, params, model_params):
    BUILT.append(params)
    return Cautious(static, vehicle, spec, params)
'''


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """An installed distribution (a .dist-info on sys.path) registering `cautious`, and a broken `broken`."""
    with installed(tmp_path, monkeypatch, "thirdparty_threat", PLUGIN,
                   "[steerstack.threats]\ncautious = thirdparty_threat\nbroken = thirdparty_threat_missing\n",
                   registry) as module:
        yield module


def test_the_shipped_baseline_registers_through_the_entry_point_group():
    assert "baseline" in registry.implementations()
    assert registry.get("baseline").NAME == "baseline"


def test_an_unknown_name_lists_the_known_ones_and_a_broken_plugin_says_why(third_party):
    with pytest.raises(ConfigError, match=r"unknown threat implementation 'nope'; known: .*baseline"):
        registry.get("nope")
    with pytest.raises(ConfigError, match="registered but failed to load: ModuleNotFoundError"):
        registry.get("broken")
    assert "cautious" in registry.implementations()  # one broken plugin takes nothing else down


def test_a_model_table_the_implementation_does_not_take_fails_naming_it():
    with pytest.raises(ConfigError, match="takes no \\[model\\] table, got \\['frames'\\]"):
        registry.from_scenario("baseline", load_scenario("construction_pedestrian"), ThreatParams(model={"frames": 3}))


def test_a_third_party_implementation_runs_in_the_evaluator_unchanged(third_party):
    sc = load_scenario("eval_golf_course")
    loop = ClosedLoop(sc, "steerstack", seed=0, threat="cautious", time_limit_s=3.0)
    assert loop.threat.model.name == "cautious" and third_party.BUILT
    trace = loop.run()
    assert trace.threat == "cautious" and trace.t_s  # it drove on the third party's tiles


def _state(x: float) -> VehicleState:
    return VehicleState(header=Header(vehicle="v", seq=1, stamp_ns=5), x=x, y=0.0, psi=0.0, v=1.0, delta=0.0)


def test_a_recorded_config_rebuilds_a_model_that_gives_the_same_tiles():
    sc = load_scenario("construction_pedestrian")
    params = ThreatParams(release_clear_s=0.5, corridor_margin_m=0.4)
    model = registry.from_scenario("baseline", sc, params)
    cfg = ThreatNode("v", model, lambda _: None).config_msg()
    assert (cfg.implementation, cfg.params["release_clear_s"], cfg.vehicle_profile["name"]) == (
        "baseline", 0.5, sc.vehicle_profile().name)
    again = registry.from_config(cfg, sc)
    assert again.params == params
    obstacles = [Obstacle(id="p", kind="pedestrian", x=4.0, y=0.5, radius_m=0.3)]
    a = model.sdf(model.initial_state(), _state(1.0), obstacles, 5)
    b = again.sdf(again.initial_state(), _state(1.0), obstacles, 5)
    assert a.shape == (1, model.spec.rows, model.spec.cols) and a.dtype == np.float32
    assert a.tobytes() == b.tobytes()


def test_a_model_file_that_hashes_differently_is_refused():
    sc = load_scenario("construction_pedestrian")
    model = registry.from_scenario("baseline", sc)
    cfg = registry.config_msg(model, Stamper("v").header())
    with pytest.raises(ConfigError, match="the model file hashes"):
        registry.from_config(msgspec.structs.replace(cfg, model_sha256="ab" * 32), sc)


def test_launch_and_demo_swap_the_threat_service_of_a_descriptor():
    from deploy.descriptor import load_descriptor, override

    desc = override(load_descriptor("default"), threat="cautious")
    (threat,) = [p for p in desc.process if p.service_name == "threat"]
    assert threat.args[-2:] == ["--threat", "cautious"]
    again = override(desc, threat="baseline")  # a second override replaces the first, never stacks
    (threat,) = [p for p in again.process if p.service_name == "threat"]
    assert threat.args.count("--threat") == 1 and threat.args[-1] == "baseline"
    others = [p.args for p in desc.process if p.service_name != "threat"]
    assert others == [p.args for p in load_descriptor("default").process if p.service_name != "threat"]
    no_threat = msgspec.structs.replace(desc, process=[p for p in desc.process if p.service_name != "threat"])
    with pytest.raises(ConfigError, match="runs no threat service"):
        override(no_threat, threat="baseline")
