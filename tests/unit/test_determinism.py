"""Determinism: the same inputs give bit-identical outputs, in one process and in a fresh one."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np

from services.local_planner.core import Planner, PlannerState
from tests import factories as F

REPO = Path(__file__).resolve().parents[2]


def scene():
    """A curved path, an offset vehicle, blocks with an inflation gradient, a danger-free threat."""
    path = F.curved_path(40.0, 0.25, 1.5, 30.0)
    s = F.state(2.1, 0.6, 0.25, 1.1, 0.05)
    tile = F.world_tile([(6.0, 0.5, 7.0, 2.5), (9.0, -2.0, 10.0, -0.6), (-5.0, -8.0, 5.0, -7.0)], s.x + 0.07,
                        s.y - 0.03, 200, 200, 0.2)
    F.inflate(tile, 0.6)
    return path, s, tile


def run_cycles(n_cycles: int = 5) -> str:
    """Closed loop for a few cycles with fresh objects; a hash of every output array's bytes."""
    planner = Planner(F.params("golf_cart", optimizer={"n_candidates": 41}), keep_rollouts=True)
    path, s, tile = scene()
    st = PlannerState()
    h = hashlib.sha256()
    for _ in range(n_cycles):
        out, st = planner.step(st, F.inputs(s, path, tile), cycle_time_ns=0)
        t, d = out.trajectory, out.diagnostics
        c = d.candidates
        arrays = [t.x, t.y, t.psi, t.v, t.delta, t.t, d.reference.x, d.reference.y, d.reference.psi, c.rates,
                  c.status, c.sum_e, c.c_max, c.i_max, c.costs.total, c.costs.goal, c.costs.heading,
                  c.costs.path, c.costs.obs, c.x, c.y]
        for a in arrays:
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(repr((t.source, t.reason, d.chosen, st.pointer, st.progress, d.completion.score, d.u_max_radps,
                       d.d_eff_m, d.lookahead_m, d.goal)).encode())
        s = F.state(t.x[0], t.y[0], t.psi[0], t.v[0], t.delta[0])
    return h.hexdigest()


def test_same_inputs_same_bits_in_one_process():
    assert run_cycles() == run_cycles()


def test_same_bits_with_a_reused_planner_and_a_fresh_one():
    planner = Planner(F.params("golf_cart"))
    path, s, tile = scene()
    a, _ = planner.step(PlannerState(), F.inputs(s, path, tile))
    planner.step(PlannerState(), F.inputs(F.state(0.0, 0.0, 0.0, 2.0), F.straight_path(), F.empty_tile()))
    b, _ = planner.step(PlannerState(), F.inputs(s, path, tile))
    c, _ = Planner(F.params("golf_cart")).step(PlannerState(), F.inputs(s, path, tile))
    for name in ("x", "y", "psi", "v", "delta", "t"):
        assert getattr(a.trajectory, name).tobytes() == getattr(b.trajectory, name).tobytes()
        assert getattr(a.trajectory, name).tobytes() == getattr(c.trajectory, name).tobytes()


def test_same_bits_in_a_fresh_process():
    script = "from tests.unit.test_determinism import run_cycles; print(run_cycles())"
    done = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == run_cycles()


def test_shortcut_on_and_off_give_the_same_bits():
    path, s, tile = scene()
    outs = []
    for shortcut in (True, False):
        planner = Planner(F.params("golf_cart", optimizer={"n_candidates": 41, "sdf_shortcut": shortcut}))
        out, _ = planner.step(PlannerState(), F.inputs(s, path, tile))
        c = out.diagnostics.candidates
        outs.append(b"".join(np.ascontiguousarray(a).tobytes() for a in (
            out.trajectory.x, out.trajectory.y, out.trajectory.delta, c.status, c.c_max, c.i_max, c.costs.total)))
    assert outs[0] == outs[1]
