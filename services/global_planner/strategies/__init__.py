"""Global-planner strategies: the contract (base.py) and the registry (registry.py).

To add one: a module with `NAME` and `plan(StrategyInput) -> DensePath` (see base.py), registered
under the `steerstack.strategies` entry-point group of its package's pyproject.toml.
"""

from services.global_planner.strategies.base import DensePath, PlanError, PlannerParams, Strategy, StrategyInput

__all__ = ["DensePath", "PlanError", "PlannerParams", "Strategy", "StrategyInput"]
