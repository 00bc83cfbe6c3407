"""Properties of the compiled hybrid A* loop's pieces (services/global_planner/strategies/lattice_search.py):
its Reeds-Shepp length is reeds_shepp.words' shortest, its cell index is floor(a / res), its heap pops in
(f, push order) order as heapq did."""

import heapq
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from services.global_planner.strategies import lattice_search as ls
from services.global_planner.strategies import reeds_shepp

coord = st.floats(-8.0, 8.0, allow_nan=False)


@settings(max_examples=400, deadline=None)
@given(x=coord, y=coord, phi=st.floats(-math.pi, math.pi))
def test_rs_length_is_the_shortest_word(x, y, phi):
    ws = reeds_shepp.words(x, y, phi)
    want = ws[0].length if ws else 0.0
    # The same formulas; the distances are sqrt(dx * dx + dy * dy) where the module uses math.hypot.
    assert math.isclose(ls.rs_length(x, y, phi), want, rel_tol=1e-9, abs_tol=1e-9)


def test_rs_length_by_hand():
    # Straight ahead 3 radii: LSL with t = v = 0; a quarter circle left: L of pi/2.
    assert math.isclose(ls.rs_length(3.0, 0.0, 0.0), 3.0)
    assert math.isclose(ls.rs_length(1.0, 1.0, math.pi / 2), math.pi / 2)


@settings(max_examples=400, deadline=None)
@given(k=st.integers(-5000, 5000), res=st.sampled_from([0.05, 0.1, 0.0375, 0.2, 0.125, 0.06]),
       offset=st.sampled_from([0.0, 1e-15, -1e-15, 1e-12, -1e-12, 0.3, 0.999999999, 0.5]))
def test_cells_is_floor_of_the_quotient(k, res, offset):
    for a in (k * res + offset * res, k * res + offset, math.nextafter(k * res, math.inf),
              math.nextafter(k * res, -math.inf)):
        assert ls._cells(a, res, 1.0 / res) == math.floor(a / res)


@settings(max_examples=100, deadline=None)
@given(fs=st.lists(st.sampled_from([0.0, 0.5, 1.0, 1.5, 2.0, 7.25]) | st.floats(0.0, 10.0), min_size=1,
                   max_size=60), pops=st.integers(0, 60))
def test_heap_pops_in_f_then_push_order(fs, pops):
    n = len(fs)
    heap_f, heap_c, heap_n = np.empty(n), np.empty(n, np.int64), np.empty(n, np.int64)
    ref, size, got, want = [], 0, [], []
    for i, f in enumerate(fs):  # pushes interleaved with pops, as a search does
        ls._push(heap_f, heap_c, heap_n, size, f, i, 100 + i)
        size += 1
        heapq.heappush(ref, (f, i, 100 + i))
        if i < pops and size:
            got.append(ls._pop(heap_f, heap_c, heap_n, size))
            size -= 1
            want.append(heapq.heappop(ref)[2])
    while size:
        got.append(ls._pop(heap_f, heap_c, heap_n, size))
        size -= 1
        want.append(heapq.heappop(ref)[2])
    assert got == want
