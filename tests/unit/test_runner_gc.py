"""A service starts with what it built frozen out of the garbage collector's scans (common/runner.py)."""

from __future__ import annotations

import gc
import signal

import msgspec

from common import runner


class _NoParams(msgspec.Struct, frozen=True):
    pass


class _FakeBus:
    def __init__(self, *_args) -> None:
        self.alive: list[str] = []

    def declare_alive(self, key: str) -> None:
        self.alive.append(key)

    def close(self) -> None:
        pass


class _Service:
    """Records how many objects were frozen when it started, then asks the runner to stop."""

    def __init__(self) -> None:
        self.frozen_at_start = -1
        self.stopped = False

    def start(self) -> None:
        self.frozen_at_start = gc.get_freeze_count()
        signal.raise_signal(signal.SIGTERM)  # the runner's handler: stop at its next wait

    def stop(self) -> None:
        self.stopped = True


def test_the_service_starts_with_its_build_frozen(monkeypatch) -> None:
    monkeypatch.setattr(runner, "Bus", _FakeBus)
    service = _Service()

    def build(bus, args, params):
        return service

    saved = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    gc.unfreeze()
    try:
        assert runner.run("dummy", build, ["--vehicle", "amr1"], params=_NoParams) == 0
    finally:
        signal.signal(signal.SIGINT, saved[0])
        signal.signal(signal.SIGTERM, saved[1])
        gc.unfreeze()
    assert service.stopped
    assert service.frozen_at_start > 0
