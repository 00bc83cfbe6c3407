"""The planner's status message from a cycle's output (services/local_planner/wire.py): each candidate's costs as
the core gave them, an infeasible one's total as -1.0."""

from __future__ import annotations

import math

import numpy as np

from benchmarks.planner_bench import paper_case
from common.clock import Stamper
from common.schemas import InputRefs
from services.local_planner.core import Planner, PlannerState
from services.local_planner.wire import status_msg


def test_each_candidates_costs_go_out_as_computed_an_infeasible_total_as_minus_one():
    case = paper_case()
    planner = Planner(case.params)
    _, state = planner.step(PlannerState(), case.inputs)
    out, _ = planner.step(state, case.inputs)
    costs = out.diagnostics.candidates.costs
    assert 0 < np.count_nonzero(costs.feasible) < costs.total.shape[0]  # some of each, so both paths are checked
    msg = status_msg(Stamper("v", lambda: 0), out, 0, True, InputRefs())
    assert msg.candidates.total == [float(t) if math.isfinite(t) else -1.0 for t in costs.total]
    assert msg.candidates.feasible == costs.feasible.tolist()
    assert msg.candidates.obs == costs.obs.tolist() and msg.chosen == costs.chosen
