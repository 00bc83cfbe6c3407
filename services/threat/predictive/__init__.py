"""The `predictive` threat implementation's entry point (README.md): tracking, a learned motion model,
time-indexed predicted occupancy and the corridor test along the predicted trajectories."""

from __future__ import annotations

from common.vehicle import VehicleProfile
from common.world import StaticMap
from services.threat.core import ThreatParams, TileSpec
from services.threat.predictive.threat import ModelParams, PredictiveThreat, load_model

NAME = "predictive"
VERSION = PredictiveThreat.version

__all__ = ["NAME", "VERSION", "ModelParams", "PredictiveThreat", "build"]


def build(static: StaticMap, vehicle: VehicleProfile, spec: TileSpec, params: ThreatParams,
          model_params: ModelParams) -> PredictiveThreat:
    return PredictiveThreat(static, vehicle, spec, params, model_params, load_model(model_params))
