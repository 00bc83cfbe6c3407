"""A fixed-rate loop on its own thread: the shells' schedule.

Ticks run at multiples of the period on time.monotonic(); a tick that
overruns by more than a period restarts the schedule instead of bursting to
catch up. An exception in one tick is logged and the loop goes on, so a bad
input cannot end a service's cycle.

Every `stats_every_s` (and at stop) the loop logs `loop_stats`: its ticks,
the missed ones (a tick that started more than one period after its slot,
and every slot skipped by a restarted schedule) and its tick durations, so an
overloaded service says so itself (`steerstack bench fleet` reads these).
"""

from __future__ import annotations

import threading
import time
from typing import Callable


def advance(slot_t: float, started: float, now: float, period_s: float) -> tuple[float, int]:
    """After a tick of slot `slot_t` that started at `started` and ended at `now`: the next tick's slot and
    the slots missed. This tick is missed if it started more than a period after its slot (preempted,
    or the wait overslept); a slot still more than a period late at `now` is skipped, and missed: the
    schedule restarts at `now` instead of bursting to catch up."""
    missed = 1 if started - slot_t > period_s else 0
    next_t = slot_t + period_s
    if next_t < now - period_s:
        missed += int((now - next_t) / period_s)
        next_t = now
    return next_t, missed


class PeriodicLoop:
    def __init__(self, name: str, period_s: float, tick: Callable[[int], None], log, *, first_delay_s: float = 0.0,
                 stats_every_s: float = 10.0):
        self.period_s = period_s
        self._tick = tick
        self._log = log
        self._first_delay_s = first_delay_s
        self._stats_every_s = stats_every_s
        self.ticks = 0  # since start
        self.missed = 0  # since start: slots started more than a period late or skipped
        self._durations: list[float] = []  # tick durations (s) since the last loop_stats
        self._interval_missed = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        self._stop.set()
        self._thread.join(timeout_s)
        if not self._thread.is_alive():
            self._report()

    def _run(self) -> None:
        next_t = time.monotonic() + self._first_delay_s
        report_t = next_t + self._stats_every_s
        i = 0
        while not self._stop.wait(max(next_t - time.monotonic(), 0.0)):
            started = time.monotonic()
            try:
                self._tick(i)
            except Exception:
                self._log.exception("tick_failed", loop=self._thread.name)
            i += 1
            now = time.monotonic()
            next_t, missed = advance(next_t, started, now, self.period_s)
            self._count(now - started, missed)
            if now >= report_t:
                self._report()
                report_t = now + self._stats_every_s

    def _count(self, duration_s: float, missed: int) -> None:
        self.ticks += 1
        self.missed += missed
        self._interval_missed += missed
        self._durations.append(duration_s)

    def _report(self) -> None:
        """One loop_stats line for the ticks since the last one (none: nothing to say)."""
        d, self._durations = sorted(self._durations), []
        missed, self._interval_missed = self._interval_missed, 0
        if not d:
            return
        ms = lambda q: round(d[min(len(d) - 1, int(q * len(d)))] * 1e3, 3)  # noqa: E731
        self._log.info("loop_stats", loop=self._thread.name, period_ms=round(self.period_s * 1e3, 3), ticks=len(d),
                       missed=missed, tick_p50_ms=ms(0.5), tick_p99_ms=ms(0.99), tick_max_ms=ms(1.0),
                       ticks_total=self.ticks, missed_total=self.missed)
