"""Strategies by name, found through the `steerstack.strategies` entry-point group.

Each entry point names an object with `NAME` and `plan` (a module, usually; see
base.py); discovery, refresh and the errors are common/plugins.py's.
"""

from __future__ import annotations

from typing import Any

from common.plugins import EntryPoints

GROUP = "steerstack.strategies"


class UnknownStrategy(LookupError):
    pass


def _check(obj: Any, value: str) -> str:
    return "" if callable(getattr(obj, "plan", None)) else f"{value} has no plan(StrategyInput) function"


_registry = EntryPoints(GROUP, _check, UnknownStrategy, "strategy")


def strategies() -> dict[str, Any]:
    """name -> strategy object, every registered strategy that loads."""
    return _registry.all()


def get(name: str) -> Any:
    return _registry.get(name)


def refresh() -> None:
    _registry.refresh()
