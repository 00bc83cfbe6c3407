"""Threat implementations by name, found through the `steerstack.threats` entry-point group.

Each entry point names a module (or object) with `NAME`, `VERSION`, `ModelParams`
(a msgspec Struct for its `[model]` table; None when it takes none) and
`build(static, vehicle, spec, params, model_params) -> ThreatModel`
(core/model.py). The shipped `baseline` and `predictive` register in
pyproject.toml the same way a third-party package does, so swapping the threat
service never means editing the shell, the evaluator or replay: they all build
through `build` here, and the ThreatConfig a service publishes names what to
rebuild (docs/threat-models.md).
"""

from __future__ import annotations

from typing import Any

import msgspec

from common.config import ConfigError
from common.plugins import EntryPoints
from common.scenario import Scenario
from common.schemas import ThreatConfig
from common.vehicle import VehicleProfile
from common.world import StaticMap, rasterize_scenario
from services.threat.core.model import ThreatModel
from services.threat.core.params import ThreatParams, TileSpec

GROUP = "steerstack.threats"
DEFAULT = "baseline"


class UnknownThreat(ConfigError):
    pass


def _check(obj: Any, value: str) -> str:
    return "" if callable(getattr(obj, "build", None)) else f"{value} has no build(static, vehicle, spec, params, model_params)"


_registry = EntryPoints(GROUP, _check, UnknownThreat, "threat implementation")


def implementations() -> dict[str, Any]:
    """name -> implementation module, every registered one that loads."""
    return _registry.all()


def get(name: str) -> Any:
    return _registry.get(name)


def refresh() -> None:
    _registry.refresh()


def model_params(impl: Any, raw: dict[str, Any]) -> Any:
    """The implementation's `[model]` table decoded into its ModelParams (ConfigError names the field)."""
    kind = getattr(impl, "ModelParams", None)
    if kind is None:
        if raw:
            raise ConfigError(f"threat implementation {impl.NAME!r} takes no [model] table, got {sorted(raw)}")
        return None
    try:
        return msgspec.convert(raw, kind)
    except (msgspec.ValidationError, ValueError) as exc:
        raise ConfigError(f"[model] of threat implementation {impl.NAME!r}: {exc}") from None


def build(name: str, static: StaticMap, vehicle: VehicleProfile, spec: TileSpec,
          params: ThreatParams = ThreatParams()) -> ThreatModel:
    impl = get(name)
    model = impl.build(static, vehicle, spec, params, model_params(impl, params.model))
    model.name = name
    return model


def from_scenario(name: str, scenario: Scenario, params: ThreatParams = ThreatParams(),
                  vehicle: VehicleProfile | None = None, static: StaticMap | None = None) -> ThreatModel:
    spec = params.tile or TileSpec.from_scenario(scenario)
    static = static if static is not None else rasterize_scenario(scenario, spec.resolution_m)
    return build(name, static, vehicle or scenario.vehicle_profile(), spec, params)


def config_msg(model: ThreatModel, header) -> ThreatConfig:
    return ThreatConfig(header=header, implementation=model.name, version=model.version,
                        params=msgspec.to_builtins(model.params), model_params=dict(model.model_params),
                        model_sha256=model.model_sha256, vehicle_profile=msgspec.structs.asdict(model.vehicle))


def params_of(cfg: ThreatConfig) -> ThreatParams:
    """The ThreatParams a recorded ThreatConfig names (ConfigError names the field)."""
    try:
        return msgspec.convert(cfg.params, ThreatParams)
    except (msgspec.ValidationError, ValueError) as exc:
        raise ConfigError(f"ThreatConfig.params: {exc}") from None


def from_config(cfg: ThreatConfig, scenario: Scenario) -> ThreatModel:
    """Rebuild a recorded threat service: its implementation, parameters and vehicle; the world is the
    scenario's (or the params' map). A model file that no longer hashes the same is refused."""
    params = params_of(cfg)
    vehicle = None
    if cfg.vehicle_profile:
        try:
            vehicle = msgspec.convert(cfg.vehicle_profile, VehicleProfile)
        except (msgspec.ValidationError, ValueError) as exc:
            raise ConfigError(f"ThreatConfig.vehicle_profile: {exc}") from None
    static = None
    if params.map:
        from common.scenario import load_world
        from common.world import rasterize

        spec = params.tile or TileSpec.from_scenario(scenario)
        world, grid = load_world(params.map)
        static = rasterize(world, spec.resolution_m, grid)
    model = from_scenario(cfg.implementation, scenario, params, vehicle, static)
    if model.model_sha256 != cfg.model_sha256:
        raise ConfigError(f"threat implementation {cfg.implementation!r}: the model file hashes "
                          f"{model.model_sha256[:12] or '(none)'}, the recording's {cfg.model_sha256[:12] or '(none)'}")
    return model
