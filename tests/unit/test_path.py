"""Path preparation: arc length, direction segments, validation (the input of stages 1-4)."""

import math

import numpy as np
import pytest

from services.local_planner.core.inputs import path_from_lists
from services.local_planner.core.path import PathError, prepare_path
from tests import factories


def raw(x, y, direction=None, segment_id=None, psi=None, v_max=None, kappa=None):
    n = len(x)
    return path_from_lists("p", 0, x, y, np.zeros(n) if psi is None else psi,
                           np.ones(n) if v_max is None else v_max, np.zeros(n) if kappa is None else kappa,
                           np.ones(n, int) if direction is None else direction,
                           np.zeros(n, int) if segment_id is None else segment_id)


def test_arc_length():
    # Steps 5 (3-4-5 triangle) and 6.
    pp = prepare_path(raw([0.0, 3.0, 3.0], [0.0, 4.0, 10.0]))
    assert pp.s.tolist() == pytest.approx([0.0, 5.0, 11.0])
    assert pp.total_arc == pytest.approx(11.0)
    assert (pp.n, pp.last) == (3, 2)


def test_direction_segments():
    pp = prepare_path(factories.cusp_path(forward_m=1.0, reverse_m=0.5, spacing_m=0.25))
    # Forward x = 0, .25, .5, .75, 1 (0..4), reverse 1, .75, .5 (5..7).
    assert pp.seg_start.tolist() == [0] * 5 + [5] * 3
    assert pp.seg_end.tolist() == [4] * 5 + [7] * 3
    assert not pp.is_final_segment(4)
    assert pp.is_final_segment(5)
    # Arc length keeps growing through the cusp (a duplicated waypoint adds 0).
    assert pp.s.tolist() == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.25, 1.5])


def test_segment_id_change_without_direction_change_splits_too():
    pp = prepare_path(raw([0.0, 1.0, 2.0, 3.0], [0.0] * 4, segment_id=np.array([0, 0, 1, 1])))
    assert pp.seg_end.tolist() == [1, 1, 3, 3]


def test_heading_unwrapped_for_interpolation():
    pp = prepare_path(raw([0.0, -1.0, -2.0], [0.0, 0.0, 0.0], psi=np.array([3.1, -3.1, -3.0])))
    assert pp.psi_unwrapped.tolist() == pytest.approx([3.1, 2 * math.pi - 3.1, 2 * math.pi - 3.0])


@pytest.mark.parametrize(
    ("path", "words"),
    [
        (raw([], []), "0 waypoint"),
        (raw([0.0], [0.0]), "1 waypoint"),
        (raw([0.0, 1.0], [0.0, float("nan")]), "y"),
        (raw([0.0, 1.0], [0.0, 0.0], v_max=np.array([1.0, -1.0])), "v_max"),
        (raw([0.0, 1.0], [0.0, 0.0], direction=np.array([1, 0])), "direction"),
        (path_from_lists("p", 0, [0.0, 1.0], [0.0, 0.0], [0.0], [1.0, 1.0], [0.0, 0.0], [1, 1], [0, 0]), "psi"),
    ],
)
def test_invalid_paths_name_the_problem(path, words):
    with pytest.raises(PathError, match=words):
        prepare_path(path)
