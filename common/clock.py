"""Time and sequence numbers at the source (shells only; cores take time as input)."""

from __future__ import annotations

import itertools
import time

from common.schemas import Header


def now_ns() -> int:
    return time.time_ns()


class Stamper:
    """Headers for one publisher: a gap-free sequence starting at 0."""

    def __init__(self, vehicle: str) -> None:
        self.vehicle = vehicle
        self._seq = itertools.count()

    def header(self, stamp_ns: int | None = None) -> Header:
        return Header(vehicle=self.vehicle, seq=next(self._seq), stamp_ns=now_ns() if stamp_ns is None else stamp_ns)
