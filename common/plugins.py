"""Implementations by name from an entry-point group: what the strategy and threat registries share.

The shipped implementations register in pyproject.toml the same way a third
party's package does, so adding one never means editing a dict. Discovery runs
once per process (`refresh()` re-reads the installed distributions: a test
that adds one); a plugin that fails to load is kept out, with why, and takes
nothing else down.
"""

from __future__ import annotations

import threading
from importlib.metadata import entry_points
from typing import Any, Callable


class EntryPoints:
    def __init__(self, group: str, check: Callable[[Any, str], str], unknown: type[Exception], what: str) -> None:
        """`check(obj, value)`: why a loaded object is not a usable implementation ("" when it is);
        `unknown`: the exception `get` raises; `what` names the kind in its message ("strategy")."""
        self.group, self._check, self._unknown, self._what = group, check, unknown, what
        self._lock = threading.Lock()
        self._found: dict[str, Any] | None = None
        self._broken: dict[str, str] = {}

    def all(self) -> dict[str, Any]:
        """name -> implementation, every registered one that loads."""
        with self._lock:
            if self._found is None:
                self._broken.clear()
                found = {}
                for ep in entry_points(group=self.group):
                    try:
                        obj = ep.load()
                    except Exception as exc:  # a broken plugin must not take the shipped ones down
                        self._broken[ep.name] = f"{type(exc).__name__}: {exc}"
                        continue
                    why = self._check(obj, ep.value)
                    if why:
                        self._broken[ep.name] = why
                        continue
                    found[ep.name] = obj
                self._found = found
            return self._found

    def get(self, name: str) -> Any:
        known = self.all()
        if name in known:
            return known[name]
        if name in self._broken:
            raise self._unknown(f"{self._what} {name!r} is registered but failed to load: {self._broken[name]}")
        listed = ", ".join(sorted(known)) or f"none (no entry points in {self.group!r}; is the package installed?)"
        raise self._unknown(f"unknown {self._what} {name!r}; known: {listed}")

    def refresh(self) -> None:
        with self._lock:
            self._found = None
