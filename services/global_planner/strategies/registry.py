"""Strategies by name, found through the `steerstack.strategies` entry-point group.

Each entry point names an object with `NAME` and `plan` (a module, usually; see
base.py). The shipped strategies register in pyproject.toml the same way a
third-party package does, so adding one never means editing a dict here.
Discovery runs once per process; `refresh()` re-reads the installed
distributions (a test that adds one).
"""

from __future__ import annotations

import threading
from importlib.metadata import entry_points
from typing import Any

GROUP = "steerstack.strategies"

_lock = threading.Lock()
_found: dict[str, Any] | None = None
_broken: dict[str, str] = {}  # entry points that failed to load, with why


class UnknownStrategy(LookupError):
    pass


def strategies() -> dict[str, Any]:
    """name -> strategy object, every registered strategy that loads."""
    global _found
    with _lock:
        if _found is None:
            _broken.clear()
            found = {}
            for ep in entry_points(group=GROUP):
                try:
                    obj = ep.load()
                except Exception as exc:  # a broken plugin must not take the shipped strategies down
                    _broken[ep.name] = f"{type(exc).__name__}: {exc}"
                    continue
                if not callable(getattr(obj, "plan", None)):
                    _broken[ep.name] = f"{ep.value} has no plan(StrategyInput) function"
                    continue
                found[ep.name] = obj
            _found = found
        return _found


def get(name: str) -> Any:
    known = strategies()
    if name in known:
        return known[name]
    if name in _broken:
        raise UnknownStrategy(f"strategy {name!r} is registered but failed to load: {_broken[name]}")
    listed = ", ".join(sorted(known)) or f"none (no entry points in {GROUP!r}; is the package installed?)"
    raise UnknownStrategy(f"unknown strategy {name!r}; known: {listed}")


def refresh() -> None:
    global _found
    with _lock:
        _found = None
