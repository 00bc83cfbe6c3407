"""Global-planner strategies, by name.

To add one: write `strategies/<name>.py` with `NAME` and `plan(StrategyInput) -> DensePath`
(see base.py) and list it in STRATEGIES below.
"""

from services.global_planner.strategies import waypoints
from services.global_planner.strategies.base import DensePath, PlanError, PlannerParams, Strategy, StrategyInput

STRATEGIES: dict[str, Strategy] = {
    waypoints.NAME: waypoints.plan,
}

__all__ = ["STRATEGIES", "DensePath", "PlanError", "PlannerParams", "Strategy", "StrategyInput"]
