"""The `baseline` threat implementation's entry point: ThreatCore (core/threat.py) behind the registry."""

from __future__ import annotations

from common.vehicle import VehicleProfile
from common.world import StaticMap
from services.threat.core import ThreatCore, ThreatParams, TileSpec

NAME = "baseline"
VERSION = ThreatCore.version
ModelParams = None  # no [model] table


def build(static: StaticMap, vehicle: VehicleProfile, spec: TileSpec, params: ThreatParams,
          model_params: None) -> ThreatCore:
    return ThreatCore(static, vehicle, spec, params)
