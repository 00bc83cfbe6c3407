"""A fixed-rate loop on its own thread: the shells' schedule.

Ticks run at multiples of the period on time.monotonic(); a tick that
overruns by more than a period restarts the schedule instead of bursting to
catch up. An exception in one tick is logged and the loop goes on, so a bad
input cannot end a service's cycle.
"""

from __future__ import annotations

import threading
import time
from typing import Callable


class PeriodicLoop:
    def __init__(self, name: str, period_s: float, tick: Callable[[int], None], log, *, first_delay_s: float = 0.0):
        self.period_s = period_s
        self._tick = tick
        self._log = log
        self._first_delay_s = first_delay_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)

    def _run(self) -> None:
        next_t = time.monotonic() + self._first_delay_s
        i = 0
        while not self._stop.wait(max(next_t - time.monotonic(), 0.0)):
            try:
                self._tick(i)
            except Exception:
                self._log.exception("tick_failed", loop=self._thread.name)
            i += 1
            next_t += self.period_s
            now = time.monotonic()
            if next_t < now - self.period_s:
                next_t = now
