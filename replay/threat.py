"""Recompute a recording's SDF tiles and threat assessments from the inputs they name.

A tile depends only on the threat implementation (rebuilt from the recorded
ThreatConfig: services/threat/registry.py), the static world (the scenario),
the VehicleState it is centred on (`state_seq`), its stamp, and the model's
state after the PerceivedObstacles up to `obstacles_seq` (folded through
`observe` in order: a tracker's tracks; nothing for the baseline): it is
recomputed with the model's `sdf` and compared cell by cell, every frame, bit
for bit. An assessment's severity, danger, forward distance and nearest
obstacle depend on the same inputs and the travel direction the corridor was
laid in (`direction`, recorded beside them), so they are recomputed with
`assess` from that state too. Both are built with the node's own message
builders (services/threat/node.py). Its `emergency` flag is not: the latch's
hysteresis state also moves on the assessments the service runs the moment a
perception message arrives, which publish nothing unless the flag changes, so
it is not recoverable from the bus.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from common import keys
from common.schemas import SdfTile, ThreatAssessment
from replay.compare import Difference, first_difference
from replay.index import MissingInput, RecordingIndex
from replay.planner import Check
from services.threat.core.model import ThreatModel
from services.threat.node import assessment_msg, sdf_tile_msg

TILE_FIELDS = ("center_x", "center_y", "resolution_m", "rows", "cols", "frames", "frame_step_s")
ASSESSMENT_FIELDS = ("severity", "danger", "forward_distance_m", "obstacle_id")


def tile_difference(recorded: SdfTile, recomputed: SdfTile) -> Difference | None:
    """The first differing scalar field, else the first cell whose float32 bits differ (row-major index)."""
    diff = first_difference(recorded, recomputed, TILE_FIELDS)
    if diff is not None:
        return diff
    a = np.frombuffer(recorded.data, np.float32)  # every frame, row-major
    b = np.frombuffer(recomputed.data, np.float32)
    if a.shape != b.shape:
        return Difference("data (cells)", None, a.size, b.size)
    cells = np.flatnonzero(a.view(np.uint32) != b.view(np.uint32))
    if cells.size == 0:
        return None
    i = int(cells[0])
    return Difference("data", i, float(a[i]), float(b[i]))


class ThreatReplay:
    """One vehicle's threat service outputs, recomputed."""

    def __init__(self, index: RecordingIndex, vehicle: str, model: ThreatModel) -> None:
        self.index = index
        self.vehicle = vehicle
        self.model = model
        self._perceived = [r.message for r in index.messages(keys.OBSTACLES, vehicle)]
        self._perceived.sort(key=lambda m: m.header.seq)

    def why_not(self) -> str:
        """Why this vehicle's threat outputs cannot be replayed at all ("" when they can)."""
        if not self.index.messages(keys.SDF, self.vehicle):
            return "no SdfTile recorded"
        if not self.index.messages(keys.OBSTACLES, self.vehicle):
            # e.g. a `replay --publish --services local_planner` run: the tiles were republished, not computed
            return "no PerceivedObstacles recorded"
        return ""

    def _inputs(self, msg, log_ns: int, where: str):
        try:
            state = self.index.get(keys.STATE, self.vehicle, msg.state_seq, log_ns).message
            obstacles = (self.index.get(keys.OBSTACLES, self.vehicle, msg.obstacles_seq, log_ns).message.obstacles
                         if msg.obstacles_seq >= 0 else [])
        except MissingInput as exc:
            raise MissingInput(f"{where}: {exc}") from None
        return state, obstacles

    def _observed(self):
        """model state after the perception messages up to each seq: a function of seq, folded once, in order."""
        mstate, k, msgs = self.model.initial_state(), 0, self._perceived

        def upto(seq: int):
            nonlocal mstate, k
            while k < len(msgs) and msgs[k].header.seq <= seq:
                mstate = self.model.observe(mstate, msgs[k])
                k += 1
            return mstate

        return upto

    def checks(self) -> Iterator[Check]:
        """Every recomputed tile and assessment; raises MissingInput where an input is not recorded."""
        upto = self._observed()
        tiles = sorted(self.index.messages(keys.SDF, self.vehicle), key=lambda r: r.message.obstacles_seq)
        for i, rec in enumerate(tiles):
            tile: SdfTile = rec.message
            state, obstacles = self._inputs(tile, rec.log_time_ns, f"sdf tile {i} (SdfTile seq {tile.header.seq})")
            recomputed = sdf_tile_msg(tile.header, self.model, upto(tile.obstacles_seq), state, obstacles,
                                      tile.obstacles_seq)
            yield Check(self.vehicle, "sdf", i, tile.header.seq, tile_difference(tile, recomputed), rec.log_time_ns)
        upto = self._observed()
        recorded = sorted((m for m in self.index.messages(keys.THREAT, self.vehicle) if m.message.direction != 0),
                          key=lambda r: r.message.obstacles_seq)
        for i, rec in enumerate(recorded):
            a: ThreatAssessment = rec.message
            state, obstacles = self._inputs(a, rec.log_time_ns, f"assessment {i} (ThreatAssessment seq {a.header.seq})")
            mstate = self.model.resume(upto(a.obstacles_seq), a.direction)
            result, _ = self.model.assess(mstate, state, obstacles, a.header.stamp_ns)
            recomputed = assessment_msg(a.header, result, state, a.obstacles_seq)
            yield Check(self.vehicle, "assessment", i, a.header.seq,
                        first_difference(a, recomputed, ASSESSMENT_FIELDS), rec.log_time_ns)
