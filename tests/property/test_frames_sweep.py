"""The sweep over a time-indexed tile (kernels.sweep_candidates over a stack of frames): each swept point read
in its own frame.

1. For random multi-frame tiles and rollouts, and a random non-decreasing frame per step, the row sweep over
   the stack's index (one table and integral per frame) equals a plain per-step full sweep (the oracle's
   cell-by-cell c_k of each point in its frame, then the hard cut and C_obs) bit for bit, at every table
   height, the shortcut on and off, over the whole tile and over the window a cycle indexes
   (`kernels.index_region`).
2. With every step in frame 0 it is the sweep of frame 0 alone, a one-frame tile, to the bit.
3. A planner trajectory on a multi-frame tile (obstacles moving from frame to frame) never touches a cell
   >= 1.0 of its step's frame: point j, t_j = j dt after the cycle, the tile age_s old, reads frame
   min(floor((t_j + age_s) / frame_step_s + 0.5), frames - 1) (docs/wire-rules.md, "Time-indexed tiles").
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.local_planner.core import PlannerState, TileIn, kernels
from tests import factories as F
from tests import oracle_planner as oracle
from tests.property.test_planner_properties import scenes
from tests.property.test_sweep_rows import sweep_scenes, trig

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def framed_scenes(draw):
    """A sweep scene whose tile is frame 0 of a stack: each later frame the one before with its cells moved a
    few cells (an obstacle walking), some cells changed, and now and then a frame equal to the one before."""
    c = draw(sweep_scenes())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_frames = draw(st.integers(1, 7))
    frames = [c["tile"]]
    for _ in range(n_frames - 1):
        prev = frames[-1]
        if rng.uniform() < 0.2:
            frames.append(prev.copy())
            continue
        nxt = np.roll(prev, (int(rng.integers(-3, 4)), int(rng.integers(-3, 4))), axis=(0, 1))
        for _ in range(int(rng.integers(0, 4))):
            nxt[int(rng.integers(0, prev.shape[0])), int(rng.integers(0, prev.shape[1]))] = rng.choice(
                [np.nan, 1.0, 0.0, rng.uniform(0.0, 1.0)])
        frames.append(np.ascontiguousarray(nxt, np.float32))
    n_steps = c["n_steps"]
    step_frame = np.sort(rng.integers(0, n_frames, n_steps)).astype(np.int64)
    return dict(c, frames=np.ascontiguousarray(np.stack(frames)), step_frame=step_frame)


def per_step_full_sweep(c, i: int) -> oracle.Sweep:
    """The plain sweep of candidate i: every cell of every swept point's body, in that point's frame."""
    fp_x, fp_y = c["fp"].x.tolist(), c["fp"].y.tolist()
    cells = [f.tolist() for f in c["frames"]]
    costs = [oracle.point_cost(cells[int(c["step_frame"][k - 1])], c["cx"], c["cy"], c["res"], float(c["tx"][i, k]),
                               float(c["ty"][i, k]), float(c["tpsi"][i, k]), fp_x, fp_y)
             for k in range(1, c["n_steps"] + 1)]
    n, peak = len(costs), c["peak"]
    c_max = max(costs)
    i_max = costs.index(c_max)
    if c_max >= 1.0:
        return oracle.Sweep(costs, c_max, i_max, oracle.COLLISION, 1.0)
    if c_max >= peak:
        c_obs = c_max * (1.0 - i_max / n) if i_max > n / 2.0 else c_max
    else:
        total = 0.0
        for cost in costs:  # summed in order, as the kernel does
            total += cost
        c_obs = total / n
    return oracle.Sweep(costs, c_max, i_max, oracle.FEASIBLE, c_obs)


def run_framed(c, levels: int, shortcut: bool, step_frame=None, region: bool = False):
    """The sweep over the stack's whole index, or (`region`) over the window the poses reach, indexed for the
    frames the steps read, as a cycle does."""
    stack = c["frames"]
    step_frame = c["step_frame"] if step_frame is None else step_frame
    fp = c["fp"]
    if region:
        index = kernels.empty_index(stack, levels)
        kernels.index_region(stack, 0, int(step_frame.max(initial=0)) + 1, c["tx"], c["ty"], *trig(c["tpsi"]), fp.x,
                             fp.y, fp.reach, float(c["cx"]), float(c["cy"]), float(c["res"]), index.sat, index.row_max,
                             index.col_max, index.box)
    else:
        index = kernels.tile_index(stack, levels)
    n_c = c["tx"].shape[0]
    out = np.empty(n_c), np.empty(n_c, np.int64), np.empty(n_c), np.empty(n_c, np.int64)
    kernels.sweep_candidates(c["tx"], c["ty"], *trig(c["tpsi"]), c["n_steps"], *index, step_frame, float(c["cx"]),
                             float(c["cy"]), float(c["res"]), fp.x, fp.y, fp.cx, fp.cy, fp.radius, shortcut,
                             float(c["peak"]), 1, *out)
    return out


@SETTINGS
@given(framed_scenes())
def test_framed_sweep_equals_a_per_step_full_sweep_bit_for_bit(c):
    expected = [per_step_full_sweep(c, i) for i in range(c["tx"].shape[0])]
    for levels in (1, c["fp"].levels, c["fp"].levels + 2):
        for shortcut in (False, True):
            for region in (False, True):
                c_max, i_max, c_obs, status = run_framed(c, levels, shortcut, region=region)
                for i, o in enumerate(expected):
                    assert (status[i], i_max[i], c_max[i]) == (o.status, o.i_max, o.c_max), (levels, shortcut, i)
                    if o.status == oracle.FEASIBLE:
                        assert c_obs[i] == o.c_obs


@SETTINGS
@given(framed_scenes(), st.booleans())
def test_every_step_in_frame_zero_is_the_one_frame_sweep(c, shortcut):
    fp = c["fp"]
    index = kernels.tile_index(np.ascontiguousarray(c["frames"][0]), fp.levels)
    n_c = c["tx"].shape[0]
    one = np.empty(n_c), np.empty(n_c, np.int64), np.empty(n_c), np.empty(n_c, np.int64)
    kernels.sweep_candidates(c["tx"], c["ty"], *trig(c["tpsi"]), c["n_steps"], *index,
                             np.zeros(c["n_steps"], np.int64), float(c["cx"]), float(c["cy"]), float(c["res"]), fp.x,
                             fp.y, fp.cx, fp.cy, fp.radius, shortcut, float(c["peak"]), 1, *one)
    framed = run_framed(c, fp.levels, shortcut, np.zeros(c["n_steps"], np.int64))
    assert [a.tobytes() for a in framed] == [b.tobytes() for b in one]


def moving_frames(tile: TileIn, rng: np.random.Generator, n_frames: int) -> np.ndarray:
    """The scene's tile as frame 0; each later frame it again with an obstacle block that walks a few cells
    per frame across the tile (a crossing pedestrian), and the walker only in its own frame."""
    rows, cols = tile.data.shape
    r, c = int(rng.integers(0, rows)), int(rng.integers(0, cols))
    dr, dc = (int(a) for a in rng.integers(-6, 7, 2))
    h, w = (int(a) for a in rng.integers(2, 12, 2))
    out = np.repeat(tile.data[None], n_frames, axis=0)
    for f in range(n_frames):
        r0, c0 = min(max(r + f * dr, 0), rows - 1), min(max(c + f * dc, 0), cols - 1)
        out[f, r0 : r0 + h, c0 : c0 + w] = 1.0
    return np.ascontiguousarray(out)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenes(), st.integers(0, 2**32 - 1), st.integers(2, 7), st.sampled_from([0.1, 0.25, 0.5]),
       st.floats(0.0, 0.3))
def test_a_trajectory_never_touches_an_obstacle_of_its_steps_frame(scene, seed, n_frames, step_s, age_s):
    planner, path, s, tile0 = scene
    stack = moving_frames(tile0, np.random.default_rng(seed), n_frames)
    tile = TileIn(stack[0], tile0.center_x, tile0.center_y, tile0.resolution_m, frames=stack, frame_step_s=step_s,
                  age_s=age_s)
    out, _ = planner.step(PlannerState(), F.inputs(s, path, tile))
    t = out.trajectory
    if t.source != "optimizer":
        assert t.source == "stop" and np.all(t.v == 0.0)
        return
    fp = planner.footprint(tile.resolution_m)
    cells = [f.tolist() for f in stack]
    for j in range(t.x.shape[0]):
        frame = min(math.floor((float(t.t[j]) + age_s) / step_s + 0.5), n_frames - 1)
        c = oracle.point_cost(cells[frame], tile.center_x, tile.center_y, tile.resolution_m, float(t.x[j]),
                              float(t.y[j]), float(t.psi[j]), fp.x.tolist(), fp.y.tolist())
        assert c < 1.0, (j, frame)
