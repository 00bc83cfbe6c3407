"""Mission FSM (services/mission_manager/core): every row of the transition table, with explicit events and times.

Each test names the rows it takes (`@takes`); `test_every_row_of_the_table_is_taken_by_a_test` fails when a
row has none, and `took` checks that the row really was the transition made.
"""

from __future__ import annotations

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import ConfigError, decode_mapping
from common.schemas import (
    Blockage,
    Completion,
    EmergencyBrake,
    GlobalPath,
    Header,
    MissionReply,
    MissionRequest,
    MissionTask,
    PlannerStatus,
    Pose2D,
    Region,
)
from services.mission_manager.core import (
    ACTIVE,
    COMPLETED,
    EMERGENCY_STOP,
    FAILED,
    IDLE,
    PAUSED,
    TABLE,
    CommandPlanner,
    MissionFsm,
    MissionParams,
    PeerChange,
    PlanResult,
    RequestPlan,
    RightOfWay,
    StateChanged,
    Tick,
    planner_command,
    state_path,
    step,
)
from services.mission_manager.core.route import remaining, waypoint_indices

HEADER = Header(vehicle="v1", seq=0, stamp_ns=0)
WAYPOINTS = [Pose2D(x=5.0, y=0.0), Pose2D(x=10.0, y=0.0), Pose2D(x=15.0, y=0.0)]
PLAN = "ACTIVE/PLANNING"
FWD = "ACTIVE/EXECUTING/FORWARD"
REV = "ACTIVE/EXECUTING/REVERSING"
STAND = "ACTIVE/EXECUTING/STANDING"
REC = "ACTIVE/RECOVERING"

_TAKEN: set[str] = set()


def takes(*rows: str):
    """Mark a test as the one that takes these rows of the table (and check they exist)."""
    for r in rows:
        assert r in TABLE, f"no row {r!r} in the transition table"
    _TAKEN.update(rows)
    return lambda fn: fn


def took(actions) -> list[str]:
    """The rows taken, in order, by the StateChanged actions."""
    return [a.transition for a in actions if isinstance(a, StateChanged) and a.transition]


# --- builders ---------------------------------------------------------------


def start_request(**kw) -> MissionRequest:
    fields = dict(action="start", mission_id="m1", waypoints=WAYPOINTS, directions=[1, 1, -1])
    fields.update(kw)
    return MissionRequest(**fields)


def line_path(x0: float, x1: float, step_m: float = 1.0, direction: int = 1) -> GlobalPath:
    """A straight path along y = 0 from x0 to x1 (inclusive), one point per `step_m`."""
    n = int(round((x1 - x0) / step_m)) + 1
    xs = [x0 + i * step_m for i in range(n)]
    return GlobalPath(header=HEADER, route_id="", revision=0, x=xs, y=[0.0] * n, psi=[0.0] * n, v_max=[1.0] * n,
                      kappa=[0.0] * n, direction=[direction] * n, segment_id=[0] * n)


def completion(done: bool) -> Completion:
    s = 1.0 if done else 0.0
    return Completion(score=s, rule_stopped_near=s, rule_passed_goal=0.0, rule_very_near=s, near_goal=s,
                      very_near_goal=s, stopped=s, high_progress=s, passed_goal=False, completed=done)


def status(reason: str = "", *, active: bool = True, done: bool = False, progress: float = 0.0, pointer: int = 0,
           route: str = "m1-r1", direction: int = 1):
    return PlannerStatus(header=HEADER, cycle_time_ns=0, active=active, reason=reason, source="optimizer",
                         stage_ns=[0] * 7, chosen=0, n_feasible=0 if reason else 10, completion=completion(done),
                         progress=progress, pointer=pointer, route_id=route, direction=direction)


def ebrake(active: bool, reason: str = "pedestrian") -> EmergencyBrake:
    return EmergencyBrake(header=HEADER, active=active, reason=reason if active else "")


def play(events, fsm: MissionFsm | None = None, params: MissionParams = MissionParams()):
    """Step through (t, event) pairs; return the final state, every action, and the state path after each."""
    fsm = fsm or MissionFsm()
    actions, trace = [], []
    for t, event in events:
        fsm, out = step(fsm, event, t, params)
        actions.extend(out)
        trace.append(state_path(fsm))
    return fsm, actions, trace


def of(kind, actions):
    return [a for a in actions if isinstance(a, kind)]


def executing(t: float = 0.0, params: MissionParams = MissionParams(), **start) -> MissionFsm:
    """A mission m1 that was started and planned at time t (route m1-r1 along x = 0..15)."""
    fsm, _, _ = play([(t, start_request(**start)), (t, PlanResult("m1-r1", ok=True, path=line_path(0, 15)))],
                     params=params)
    assert state_path(fsm) == FWD
    return fsm


def ok(route_id: str, x0: float = 0.0, x1: float = 15.0, direction: int = 1) -> PlanResult:
    return PlanResult(route_id, ok=True, path=line_path(x0, x1, direction=direction))


# --- start, planning --------------------------------------------------------


@takes("start")
def test_start_from_idle_requests_a_plan_and_keeps_the_planner_inactive():
    fsm, actions = step(MissionFsm(), start_request(context="precision_arrival"), 0.0)
    assert state_path(fsm) == PLAN and took(actions) == ["start"]
    assert of(RequestPlan, actions) == [RequestPlan("m1-r1", "m1", tuple(WAYPOINTS), (1, 1, -1), "waypoints")]
    assert of(CommandPlanner, actions) == [CommandPlanner(False, "precision_arrival", "", "m1")]
    assert of(StateChanged, actions)[0].to_state == PLAN and of(StateChanged, actions)[0].task_index == 0
    assert actions[-1] == MissionReply(ok=True, state=ACTIVE, reason="planning")


@takes("planned")
def test_plan_ok_executes_with_the_planner_active_on_the_route_and_context():
    fsm, _ = step(MissionFsm(), start_request(context="reverse_docking"), 0.0)
    fsm, actions = step(fsm, ok("m1-r1"), 0.5)
    assert state_path(fsm) == FWD and took(actions) == ["planned"]
    assert of(CommandPlanner, actions) == [CommandPlanner(True, "reverse_docking", "m1-r1", "m1")]
    assert fsm.route.indices == (5, 10, 15)
    assert fsm.entered_s == 0.5


def test_a_route_that_begins_reversing_executes_reversing():
    fsm, _, trace = play([(0.0, start_request()), (0.5, ok("m1-r1", direction=-1))])
    assert trace == [PLAN, REV]


@takes("plan_failed")
def test_plan_failure_fails_with_the_planners_reason():
    fsm, _ = step(MissionFsm(), start_request(), 0.0)
    fsm, actions = step(fsm, PlanResult("m1-r1", ok=False, reason="waypoint 2 inside an obstacle"), 0.3)
    assert fsm.state == FAILED and took(actions) == ["plan_failed"]
    assert "waypoint 2 inside an obstacle" in fsm.reason
    assert not planner_command(fsm).active
    assert of(StateChanged, actions)[0].reason == fsm.reason


def test_plan_ok_without_a_path_fails():
    fsm, _ = step(MissionFsm(), start_request(), 0.0)
    fsm, _ = step(fsm, PlanResult("m1-r1", ok=True, path=None), 0.3)
    assert fsm.state == FAILED and "no path" in fsm.reason


def test_a_plan_result_for_another_route_is_ignored():
    fsm, _ = step(MissionFsm(), start_request(), 0.0)
    after, actions = step(fsm, ok("old-r9"), 0.3)
    assert after == fsm and actions == []


@takes("plan_timeout")
def test_unanswered_plan_fails_after_plan_timeout():
    fsm, _ = step(MissionFsm(), start_request(), 0.0)
    fsm, _ = step(fsm, Tick(), 5.0)
    assert state_path(fsm) == PLAN  # 5.0 s is not > plan_timeout_s = 5 s
    fsm, actions = step(fsm, Tick(), 5.01)
    assert fsm.state == FAILED and "unanswered" in fsm.reason and took(actions) == ["plan_timeout"]


def test_an_unanswered_replan_also_times_out():
    fsm, actions, trace = play([(1.0, status("no_feasible_trajectory")), (4.5, Tick()), (9.6, Tick())], executing())
    assert trace[-2:] == [REC, FAILED] and took(actions)[-1] == "plan_timeout"


@pytest.mark.parametrize(
    ("request_", "reason_part"),
    [
        (start_request(waypoints=[], directions=[]), "at least one waypoint"),
        (start_request(directions=[1]), "directions has 1 entries"),
        (start_request(directions=[1, 0, 1]), "+1 or -1"),
        (start_request(context="parking_lot"), "unknown context 'parking_lot'"),
        (MissionRequest(action="start", tasks=[MissionTask(kind="park", waypoints=[Pose2D(1.0, 2.0)])]),
         "tasks[0] (park): the goal needs a heading"),
        (MissionRequest(action="start", tasks=[MissionTask(kind="goto", waypoints=WAYPOINTS)]),
         "tasks[0] (goto): one goal pose, got 3"),
        (MissionRequest(action="start", tasks=[MissionTask(kind="cover", waypoints=WAYPOINTS)]),
         "tasks[0] (cover): implement_width_m must be > 0"),
        (MissionRequest(action="start", tasks=[MissionTask(kind="wait", duration_s=-1.0)]),
         "tasks[0] (wait): duration_s -1.0 must be in [0, 3600]"),
        (MissionRequest(action="start", tasks=[MissionTask(kind="wait", waypoints=WAYPOINTS)]),
         "a wait task has no waypoints"),
        (MissionRequest(action="start", tasks=[MissionTask(kind="route", waypoints=[Pose2D(float("nan"), 0.0)])]),
         "waypoints must be finite"),
        (MissionRequest(action="start", tasks=[MissionTask(kind="route", waypoints=WAYPOINTS, context="moon")]),
         "tasks[0] (route): unknown context 'moon'"),
        (MissionRequest(action="start", waypoints=WAYPOINTS, tasks=[MissionTask(kind="wait")]), "not both"),
    ],
)
def test_bad_start_requests_are_rejected_in_idle(request_, reason_part):
    fsm, actions = step(MissionFsm(), request_, 0.0)
    assert fsm.state == IDLE
    assert actions == [MissionReply(ok=False, state=IDLE, reason=actions[0].reason)]
    assert reason_part in actions[0].reason


def test_load_keeps_a_mission_that_a_start_without_waypoints_starts():
    fsm, actions = step(MissionFsm(), start_request(action="load", mission_id="op1"), 0.0)
    assert fsm.state == IDLE and fsm.loaded.mission_id == "op1"
    assert actions == [MissionReply(ok=True, state=IDLE, reason="loaded mission op1: 1 tasks (route)")]
    fsm, actions = step(fsm, MissionRequest(action="start"), 1.0)
    assert state_path(fsm) == PLAN and fsm.mission.mission_id == "op1"
    assert of(RequestPlan, actions) == [RequestPlan("op1-r1", "op1", tuple(WAYPOINTS), (1, 1, -1), "waypoints")]


def test_a_start_with_waypoints_wins_over_the_loaded_mission_and_a_bad_load_is_refused():
    fsm, _ = step(MissionFsm(), start_request(action="load", mission_id="op1"), 0.0)
    fsm, _ = step(fsm, start_request(mission_id="direct"), 1.0)
    assert fsm.mission.mission_id == "direct"
    after, actions = step(MissionFsm(), start_request(action="load", context="parking_lot"), 0.0)
    assert after == MissionFsm() and not actions[0].ok and "unknown context 'parking_lot'" in actions[0].reason
    after, actions = step(MissionFsm(), start_request(action="load", waypoints=[], directions=[]), 0.0)
    assert not actions[0].ok and actions[0].reason.startswith("load needs at least one waypoint")


def test_start_while_active_is_rejected_and_changes_nothing():
    fsm = executing()
    after, actions = step(fsm, start_request(mission_id="m2"), 1.0)
    assert after == fsm
    assert actions == [MissionReply(ok=False, state=ACTIVE, reason="mission m1 is ACTIVE; abort it first")]


def test_start_after_completion_starts_a_new_mission_with_a_generated_id():
    fsm, _, _ = play([(1.0, status(done=True))], executing())
    fsm, actions = step(fsm, start_request(mission_id=""), 2.0)
    assert state_path(fsm) == PLAN and fsm.mission.mission_id == "mission-2" and took(actions) == ["start"]
    assert of(RequestPlan, actions)[0].route_id == "mission-2-r2"  # route ids never repeat
    assert fsm.progress == 0.0 and fsm.replans == 0


def test_status_request_reports_without_changing_anything():
    fsm = executing()
    after, actions = step(fsm, MissionRequest(action="status"), 1.0)
    assert after == fsm and actions == [MissionReply(ok=True, state=ACTIVE, reason=fsm.reason)]


# --- tasks ------------------------------------------------------------------

TASKS = [
    MissionTask(kind="goto", waypoints=[Pose2D(10.0, 0.0, 0.0)], name="to-dock"),
    MissionTask(kind="wait", duration_s=5.0),
    MissionTask(kind="park", waypoints=[Pose2D(20.0, 3.0, 1.57)]),
    MissionTask(kind="cover", waypoints=[Pose2D(0.0, 0.0), Pose2D(30.0, 0.0), Pose2D(30.0, 20.0)],
                implement_width_m=3.0, headland_m=6.0),
]


@takes("task_done", "task_done_waiting", "mission_done")
def test_a_mission_runs_its_tasks_in_order_with_each_kinds_strategy_and_context():
    start = MissionRequest(action="start", mission_id="t", tasks=TASKS)
    events = [
        (0.0, start), (0.1, ok("t-r1", 0, 10)),
        (5.0, status(done=True, route="t-r1")),  # goto done -> the wait
        (7.0, Tick()), (10.0, Tick()),  # 5 s standing
        (10.1, ok("t-r2", 10, 20)),
        (20.0, status(done=True, route="t-r2")),
        (20.1, ok("t-r3", 0, 30)),
        (60.0, status(done=True, route="t-r3")),
    ]
    fsm, actions, trace = play(events)
    assert trace == [PLAN, FWD, STAND, STAND, PLAN, FWD, PLAN, FWD, COMPLETED]
    assert took(actions) == ["start", "planned", "task_done_waiting", "task_done", "planned", "task_done", "planned",
                             "mission_done"]
    plans = of(RequestPlan, actions)
    assert [(p.strategy, p.waypoints) for p in plans] == [
        ("auto", (Pose2D(10.0, 0.0, 0.0),)), ("hybrid_astar", (Pose2D(20.0, 3.0, 1.57),)),
        ("coverage", tuple(TASKS[3].waypoints))]
    assert (plans[2].implement_width_m, plans[2].headland_m) == (3.0, 6.0)
    contexts = [c.context for c in of(CommandPlanner, actions) if c.active]
    assert contexts == ["precision_arrival", "reverse_docking", "open_area_following"]
    # The wait stands with the planner inactive (it holds the vehicle at rest).
    assert [c.active for c in of(CommandPlanner, actions)][:3] == [False, True, False]
    assert fsm.progress == 1.0 and "task 4/4" in of(StateChanged, actions)[-3].reason


def test_a_finished_routes_completion_still_in_flight_does_not_complete_the_next_task():
    start = MissionRequest(action="start", mission_id="t", tasks=[TASKS[0], TASKS[2]])
    fsm, _, trace = play([(0.0, start), (0.1, ok("t-r1", 0, 10)), (5.0, status(done=True, route="t-r1")),
                          (5.1, ok("t-r2", 10, 20)), (5.2, status(done=True, route="t-r1"))])
    assert trace[-1] == FWD and fsm.task_index == 1


@takes("start_waiting")
def test_a_mission_that_starts_with_a_wait_stands_then_completes():
    start = MissionRequest(action="start", mission_id="w", tasks=[MissionTask(kind="wait", duration_s=2.0)])
    fsm, actions, trace = play([(0.0, start), (1.0, Tick()), (2.0, Tick())])
    assert trace == [STAND, STAND, COMPLETED] and took(actions) == ["start_waiting", "mission_done"]
    assert of(RequestPlan, actions) == [] and not any(c.active for c in of(CommandPlanner, actions))


def test_consecutive_waits_each_stand_their_own_time():
    start = MissionRequest(action="start", tasks=[MissionTask(kind="wait", duration_s=2.0),
                                                  MissionTask(kind="wait", duration_s=3.0)])
    _, _, trace = play([(0.0, start), (2.0, Tick()), (4.9, Tick()), (5.0, Tick())])
    assert trace == [STAND, STAND, STAND, COMPLETED]


def test_a_waits_clock_stops_during_an_emergency_stop():
    start = MissionRequest(action="start", tasks=[MissionTask(kind="wait", duration_s=4.0)])
    _, actions, trace = play([(0.0, start), (1.0, ebrake(True)), (10.0, ebrake(False)), (12.9, Tick()), (13.0, Tick())])
    assert trace == [STAND, EMERGENCY_STOP, STAND, STAND, COMPLETED]


def test_progress_gives_each_task_an_equal_share():
    start = MissionRequest(action="start", mission_id="t", tasks=TASKS[:2])
    fsm, _, _ = play([(0.0, start), (0.1, ok("t-r1", 0, 10)), (1.0, status(progress=0.5, route="t-r1"))])
    assert fsm.progress == pytest.approx(0.25)
    fsm, _, _ = play([(5.0, status(done=True, route="t-r1")), (7.5, Tick())], fsm)
    assert fsm.progress == pytest.approx(0.5 + 0.5 * 2.5 / 5.0)


# --- direction ----------------------------------------------------------------


@takes("reversing", "forward")
def test_the_planners_direction_switches_execute_reversing_and_forward():
    fsm, actions, trace = play([(1.0, status(direction=-1)), (2.0, status(direction=-1)), (3.0, status(direction=1))],
                               executing())
    assert trace == [REV, REV, FWD] and took(actions) == ["reversing", "forward"]
    assert all(c.active for c in of(CommandPlanner, actions))


def test_another_routes_direction_is_ignored():
    _, _, trace = play([(1.0, status(direction=-1, route="m1-r0"))], executing())
    assert trace == [FWD]


# --- planner status: completion, progress -----------------------------------


def test_completion_completes_and_deactivates_the_planner():
    fsm, actions = step(executing(), status(done=True, progress=0.97), 9.0)
    assert fsm.state == COMPLETED and fsm.progress == 1.0
    assert of(CommandPlanner, actions) == [CommandPlanner(False, "open_area_following", "m1-r1", "m1")]


def test_reason_completed_also_completes():
    fsm, _ = step(executing(), status("completed"), 9.0)
    assert fsm.state == COMPLETED


def test_an_inactive_planner_status_is_ignored():
    fsm = executing()
    after, actions = step(fsm, status("inactive", active=False, done=True), 1.0)
    assert after == fsm and actions == []


def test_progress_follows_the_planner():
    fsm, _ = step(executing(), status(progress=0.4, pointer=6), 1.0)
    assert fsm.progress == 0.4 and fsm.pointer == 6
    fsm, _ = step(fsm, status(progress=1.7), 1.1)  # out-of-range input stays within MissionState's [0, 1]
    assert fsm.progress == 1.0


def test_statuses_outside_execution_are_ignored():
    fsm, _ = step(MissionFsm(), start_request(), 0.0)
    after, actions = step(fsm, status("no_feasible_trajectory"), 0.1)
    assert after == fsm and actions == []


def test_a_planner_without_a_path_holds_and_stalls_the_mission():
    fsm, _, trace = play([(1.0, status("no_path", route="")), (11.01, Tick())], executing())
    assert trace == [FWD, FAILED] and fsm.reason == "no_path for > 10 s"


# --- emergency brake --------------------------------------------------------


@takes("emergency", "released")
def test_ebrake_rising_stops_with_the_planner_still_active_and_falling_resumes():
    fsm = executing()
    fsm, actions = step(fsm, ebrake(True), 2.0)
    assert fsm.state == EMERGENCY_STOP and fsm.reason == "emergency brake: pedestrian"
    assert took(actions) == ["emergency"]
    assert of(CommandPlanner, actions) == []  # unchanged: still active on m1-r1
    assert planner_command(fsm).active
    same, actions = step(fsm, ebrake(True), 2.1)  # the 10 Hz heartbeat is not an edge
    assert same == fsm and actions == []
    fsm, actions = step(fsm, ebrake(False), 3.0)
    assert state_path(fsm) == FWD and took(actions) == ["released"]
    assert fsm.reason == "emergency brake released"
    assert of(StateChanged, actions)[0].from_state == EMERGENCY_STOP


def test_a_reversing_vehicle_returns_to_reversing_after_the_brake():
    _, _, trace = play([(1.0, status(direction=-1)), (2.0, ebrake(True)), (3.0, ebrake(False))], executing())
    assert trace == [REV, EMERGENCY_STOP, REV]


@takes("emergency_timeout")
def test_emergency_stop_longer_than_the_timeout_fails():
    fsm, actions, trace = play([(1.0, ebrake(True)), (61.0, Tick()), (61.01, Tick())], executing())
    assert trace == [EMERGENCY_STOP, EMERGENCY_STOP, FAILED] and took(actions)[-1] == "emergency_timeout"
    assert fsm.reason == "emergency stop lasted > 60 s"
    assert not planner_command(fsm).active


def test_completion_waits_for_the_ebrake_release():
    _, _, trace = play([(1.0, ebrake(True)), (2.0, status(done=True)), (3.0, ebrake(False)), (3.1, status(done=True))],
                       executing())
    assert trace == [EMERGENCY_STOP, EMERGENCY_STOP, FWD, COMPLETED]


@takes("planned_in_emergency")
def test_ebrake_during_planning_enters_emergency_stop_once_planned():
    fsm, actions, trace = play([(0.0, start_request()), (0.1, ebrake(True)), (0.2, ok("m1-r1"))])
    assert trace == [PLAN, PLAN, EMERGENCY_STOP] and took(actions)[-1] == "planned_in_emergency"
    assert planner_command(fsm).active


# --- no feasible trajectory: wait, replan, fail -----------------------------


@takes("replan", "replanned")
def test_no_feasible_waits_then_replans_to_the_remaining_waypoints():
    fsm, actions, trace = play(
        [
            (1.0, status("no_feasible_trajectory", pointer=7)),
            (4.0, Tick()),  # held 3.0 s: not yet > 3 s
            (4.01, Tick()),
        ],
        executing(),
    )
    assert trace == [FWD, FWD, REC] and took(actions) == ["replan"]
    assert fsm.reason == "no_feasible_trajectory for > 3 s: replan 1/2"
    # pointer 7 is past waypoint 0 (index 5): replan to waypoints 1 and 2 with their directions
    # ... with the obstacle-aware strategy (replan_strategy "auto"), not the mission's own
    assert of(RequestPlan, actions) == [RequestPlan("m1-r2", "m1", tuple(WAYPOINTS[1:]), (1, -1), "auto")]
    assert planner_command(fsm) == CommandPlanner(True, "open_area_following", "m1-r1", "m1")  # keeps stopping safely

    fsm, actions = step(fsm, ok("m1-r2", 7, 15), 4.5)
    assert state_path(fsm) == FWD and took(actions) == ["replanned"]
    assert of(CommandPlanner, actions) == [CommandPlanner(True, "open_area_following", "m1-r2", "m1")]
    assert fsm.route.indices == (3, 8)


def test_the_hold_shows_in_the_reason_and_in_the_state():
    fsm, actions, _ = play([(1.0, status("no_feasible_trajectory"))], executing())
    assert fsm.hold == "no_feasible_trajectory" and fsm.reason == "no_feasible_trajectory"
    (change,) = of(StateChanged, actions)
    assert change.transition == "" and change.from_state == change.to_state == FWD


def test_replan_strategy_empty_keeps_the_tasks_own():
    params = MissionParams(replan_strategy="")
    _, actions, _ = play([(1.0, status("no_feasible_trajectory", pointer=7)), (4.01, Tick())],
                         executing(params=params), params)
    assert of(RequestPlan, actions)[0].strategy == "waypoints"


def test_a_cover_task_replans_the_whole_field_with_coverage():
    task = TASKS[3]
    fsm, actions, _ = play([(0.0, MissionRequest(action="start", mission_id="c", tasks=[task])),
                            (0.1, ok("c-r1", 0, 30)), (1.0, status("blocked", pointer=12, route="c-r1")),
                            (4.5, Tick())])
    replan = of(RequestPlan, actions)[-1]
    assert (replan.strategy, replan.waypoints, replan.implement_width_m) == ("coverage", tuple(task.waypoints), 3.0)


def test_a_short_no_feasible_blip_clears_without_replanning():
    fsm, actions, trace = play([(1.0, status("no_feasible_trajectory")), (3.5, status("")), (10.0, Tick())],
                               executing())
    assert trace == [FWD, FWD, FWD]
    assert fsm.reason == "cleared: no_feasible_trajectory" and fsm.hold == ""
    assert of(RequestPlan, actions) == []


@takes("replans_exhausted")
def test_more_than_max_replans_fails():
    events = []
    for n, t in enumerate((1.0, 10.0), start=2):  # two replans, each answered
        events += [(t, status("no_feasible_trajectory", route=f"m1-r{n - 1}")), (t + 3.5, Tick()), (t + 4.0, ok(f"m1-r{n}"))]
    events += [(20.0, status("no_feasible_trajectory", route="m1-r3")), (23.0, Tick()), (23.5, Tick())]
    fsm, actions, trace = play(events, executing())
    assert [a.route_id for a in of(RequestPlan, actions)] == ["m1-r2", "m1-r3"]
    assert trace[-2] == FWD and fsm.state == FAILED and took(actions)[-1] == "replans_exhausted"
    assert fsm.reason == "no_feasible_trajectory for > 3 s after 2 replans"


def test_replans_are_counted_per_task():
    start = MissionRequest(action="start", mission_id="t", tasks=[TASKS[0], TASKS[2]])
    params = MissionParams(max_replans=1)
    fsm, _, _ = play([(0.0, start), (0.1, ok("t-r1", 0, 10)), (1.0, status("blocked", route="t-r1")),
                      (4.5, Tick()), (5.0, ok("t-r2", 0, 10)), (6.0, status(done=True, route="t-r2")),
                      (6.1, ok("t-r3", 10, 20)), (7.0, status("blocked", route="t-r3")), (10.5, Tick())], params=params)
    assert state_path(fsm) == REC and fsm.replans == 1


def test_max_replans_zero_fails_on_the_first_blocked_wait():
    params = MissionParams(max_replans=0, wait_before_replan_s=1.0)
    fsm, _, _ = play([(1.0, status("no_feasible_trajectory")), (2.5, Tick())], executing(params=params), params)
    assert fsm.state == FAILED


def blocked_status(x: float, pointer: int = 6, route: str = "m1-r1"):
    return msgspec.structs.replace(status("blocked", pointer=pointer, route=route),
                                   blockage=Blockage(distance_m=0.5, x=x, y=0.0, radius_m=0.45))


@takes("replan_failed")
def test_blocked_waits_then_replans_round_the_blocked_region():
    fsm, actions, trace = play([(1.0, blocked_status(8.0)), (4.01, Tick())], executing())
    assert trace == [FWD, REC]
    (plan,) = of(RequestPlan, actions)
    assert plan.avoid == (Region(x=8.0, y=0.0, radius_m=0.45),)
    assert fsm.reason == "blocked for > 3 s: replan 1/2" and fsm.recovering_from == "blocked"
    # The replan is refused (the strategy cannot route round it): the mission fails, saying it was blocked.
    fsm, actions = step(fsm, PlanResult("m1-r2", ok=False, reason="waypoints: the route passes through avoid[0]"), 4.5)
    assert fsm.state == FAILED and fsm.reason.startswith("blocked: replan m1-r2 failed: waypoints: the route")
    assert took(actions) == ["replan_failed"]
    assert planner_command(fsm).active is False  # the planner holds the vehicle at rest


def test_blocked_regions_accumulate_and_the_replan_limit_fails_with_blocked():
    events = [(1.0, blocked_status(8.0)), (4.5, Tick()), (5.0, ok("m1-r2")),
              (10.0, blocked_status(11.0, route="m1-r2")), (13.5, Tick()), (14.0, ok("m1-r3")),
              (20.0, blocked_status(11.0, route="m1-r3")), (23.5, Tick())]
    fsm, actions, _ = play(events, executing())
    assert [a.avoid for a in of(RequestPlan, actions)] == [
        (Region(8.0, 0.0, 0.45),), (Region(8.0, 0.0, 0.45), Region(11.0, 0.0, 0.45))]
    assert fsm.state == FAILED and fsm.reason == "blocked for > 3 s after 2 replans"


def test_ebrake_abandons_a_replan_in_flight():
    fsm, _, trace = play(
        [
            (1.0, status("no_feasible_trajectory")),
            (4.5, Tick()),
            (4.6, ebrake(True)),
            (4.7, ok("m1-r2")),  # too late: ignored
            (5.0, ebrake(False)),
        ],
        executing(),
    )
    assert trace == [FWD, REC, EMERGENCY_STOP, EMERGENCY_STOP, FWD]
    assert fsm.route.route_id == "m1-r1" and fsm.pending is None


@takes("stalled")
def test_other_planner_holds_fail_after_the_stall_timeout():
    fsm, actions, trace = play([(1.0, status("no_sdf")), (11.0, Tick()), (11.01, Tick())], executing())
    assert trace == [FWD, FWD, FAILED] and took(actions) == ["stalled"]
    assert fsm.reason == "no_sdf for > 10 s"


def test_a_changed_hold_reason_restarts_the_hold_timer():
    _, _, trace = play([(1.0, status("stale_sdf")), (8.0, status("no_feasible_trajectory")), (11.5, Tick())],
                       executing())
    assert trace[-1] == REC  # 3.5 s of no_feasible, not 10.5 s of stale_sdf


# --- peers ------------------------------------------------------------------


@takes("peer_lost")
def test_a_lost_planner_is_an_emergency_stop_and_its_return_resumes():
    fsm, actions, trace = play(
        [(0.0, PeerChange("local_planner", True)), (1.0, PeerChange("local_planner", False)), (2.5, Tick()),
         (9.0, PeerChange("local_planner", True))],
        executing(),
    )
    assert trace == [FWD, EMERGENCY_STOP, EMERGENCY_STOP, FWD]
    assert took(actions) == ["peer_lost", "released"]
    assert of(StateChanged, actions)[0].reason == "peer_lost: local_planner"
    assert fsm.reason == "peer local_planner back"


def test_a_lost_threat_abandons_a_replan_and_stops():
    _, _, trace = play([(0.0, PeerChange("threat", True)), (1.0, status("blocked")), (4.5, Tick()),
                        (4.6, PeerChange("threat", False))], executing())
    assert trace[-2:] == [REC, EMERGENCY_STOP]


@takes("peer_back_fail")
def test_peer_return_fail_fails_the_mission_when_the_peer_is_back():
    params = MissionParams(peer_return="fail")
    fsm, actions, trace = play(
        [(0.0, PeerChange("threat", True)), (1.0, PeerChange("threat", False)), (3.0, PeerChange("threat", True))],
        executing(params=params), params)
    assert trace == [FWD, EMERGENCY_STOP, FAILED] and took(actions)[-1] == "peer_back_fail"


@takes("peer_timeout")
def test_lost_peer_fails_after_the_peer_timeout_naming_it():
    fsm, actions, trace = play(
        [(0.0, PeerChange("threat", True)), (1.0, PeerChange("threat", False)), (31.0, Tick()), (31.01, Tick())],
        executing(),
    )
    assert trace[-2:] == [EMERGENCY_STOP, FAILED] and took(actions)[-1] == "peer_timeout"
    assert fsm.reason == "peer_lost: threat gone for > 30 s"


def test_the_brake_and_a_lost_peer_both_release_before_the_vehicle_runs():
    _, _, trace = play(
        [(0.0, PeerChange("local_planner", True)), (1.0, ebrake(True)), (2.0, PeerChange("local_planner", False)),
         (3.0, ebrake(False)), (4.0, PeerChange("local_planner", True))],
        executing(),
    )
    assert trace == [FWD, EMERGENCY_STOP, EMERGENCY_STOP, EMERGENCY_STOP, FWD]


def test_a_peer_lost_while_planning_stops_the_route_once_planned():
    fsm, actions, trace = play([(0.0, PeerChange("threat", True)), (0.1, start_request()),
                                (0.2, PeerChange("threat", False)), (0.3, ok("m1-r1"))])
    assert trace[-1] == EMERGENCY_STOP and fsm.reason == "route m1-r1 planned; peer_lost: threat"


def test_a_peer_never_seen_alive_and_non_execution_peers_do_not_matter():
    after, _, _ = play(
        [(1.0, PeerChange("threat", False)), (1.0, PeerChange("global_planner", True)),
         (2.0, PeerChange("global_planner", False)), (9.0, Tick())],
        executing(),
    )
    assert state_path(after) == FWD


# --- operator: pause, resume, abort -----------------------------------------


@takes("pause", "resume")
def test_pause_deactivates_and_resume_reactivates():
    fsm, actions = step(executing(), MissionRequest(action="pause"), 1.0)
    assert fsm.state == PAUSED and not planner_command(fsm).active and took(actions) == ["pause"]
    assert of(CommandPlanner, actions)[0].active is False
    fsm, _ = step(fsm, Tick(), 500.0)  # no timeout while paused
    assert fsm.state == PAUSED
    fsm, actions = step(fsm, MissionRequest(action="resume"), 501.0)
    assert state_path(fsm) == FWD and took(actions) == ["resume"]
    assert of(CommandPlanner, actions) == [CommandPlanner(True, "open_area_following", "m1-r1", "m1")]
    assert actions[-1] == MissionReply(ok=True, state=ACTIVE, reason="resumed")


@takes("resume_in_emergency")
def test_resume_while_the_ebrake_stands_enters_emergency_stop():
    _, actions, trace = play(
        [(1.0, ebrake(True)), (2.0, MissionRequest(action="pause")), (3.0, MissionRequest(action="resume"))],
        executing())
    assert trace == [EMERGENCY_STOP, PAUSED, EMERGENCY_STOP] and took(actions)[-1] == "resume_in_emergency"


def test_a_peer_lost_while_paused_stops_the_resume():
    _, _, trace = play([(0.0, PeerChange("local_planner", True)), (1.0, MissionRequest(action="pause")),
                        (2.0, PeerChange("local_planner", False)), (3.0, MissionRequest(action="resume"))],
                       executing())
    assert trace[-1] == EMERGENCY_STOP


@pytest.mark.parametrize("action", ["pause", "resume"])
def test_pause_and_resume_are_rejected_when_they_make_no_sense(action):
    fsm, actions = step(MissionFsm(), MissionRequest(action=action), 0.0)
    assert fsm.state == IDLE and actions[-1].ok is False


def test_pause_while_planning_is_refused_with_the_reason():
    fsm, _ = step(MissionFsm(), start_request(), 0.0)
    after, actions = step(fsm, MissionRequest(action="pause"), 0.1)
    assert after == fsm and not actions[-1].ok and "while planning" in actions[-1].reason


@takes("abort")
@pytest.mark.parametrize("setup", ["planning", "executing", "ebrake", "paused", "failed"])
def test_abort_returns_to_idle_with_the_planner_inactive(setup):
    events = {
        "planning": [(0.0, start_request())],
        "executing": [(0.0, start_request()), (0.1, ok("m1-r1"))],
        "ebrake": [(0.0, start_request()), (0.1, ok("m1-r1")), (1.0, ebrake(True))],
        "paused": [(0.0, start_request()), (0.1, ok("m1-r1")), (1.0, MissionRequest(action="pause"))],
        "failed": [(0.0, start_request()), (0.1, PlanResult("m1-r1", ok=False, reason="x"))],
    }[setup]
    fsm, _, _ = play(events)
    fsm, actions = step(fsm, MissionRequest(action="abort"), 2.0)
    assert fsm.state == IDLE and fsm.mission is None and fsm.pending is None and took(actions) == ["abort"]
    assert planner_command(fsm) == CommandPlanner(False, "open_area_following", "", "")
    assert actions[-1] == MissionReply(ok=True, state=IDLE, reason="mission m1 aborted")
    assert of(StateChanged, actions)[0].mission_id == "m1"


def test_abort_in_idle_is_harmless():
    fsm, actions = step(MissionFsm(), MissionRequest(action="abort"), 0.0)
    assert fsm == MissionFsm() and actions == [MissionReply(ok=True, state=IDLE, reason="nothing to abort")]


# --- right of way (a fleet's reservation table) ------------------------------------

YIELD = "ACTIVE/EXECUTING/YIELDING"


@takes("yield", "proceed")
def test_a_refused_right_of_way_yields_with_the_planner_held_and_a_grant_drives_on():
    fsm, actions = step(executing(), RightOfWay(granted=False, reason="amr1 holds the way ahead"), 1.0)
    assert state_path(fsm) == YIELD and took(actions) == ["yield"]
    assert fsm.reason == "yielding: amr1 holds the way ahead"
    assert of(CommandPlanner, actions) == [CommandPlanner(False, "open_area_following", "m1-r1", "m1")]
    same, actions = step(fsm, RightOfWay(granted=False, reason="amr1 holds the way ahead"), 1.1)
    assert same == fsm and actions == []  # refused again: nothing new
    fsm, actions = step(fsm, RightOfWay(granted=True), 2.0)
    assert state_path(fsm) == FWD and took(actions) == ["proceed"] and fsm.reason == "right of way granted"
    assert of(CommandPlanner, actions) == [CommandPlanner(True, "open_area_following", "m1-r1", "m1")]


def test_right_of_way_matters_only_while_a_route_is_driven():
    planning, _ = step(MissionFsm(), start_request(), 0.0)
    assert step(planning, RightOfWay(granted=False, reason="x"), 0.1) == (planning, [])
    fsm = executing()
    assert step(fsm, RightOfWay(granted=True), 0.1) == (fsm, [])
    stopped, _ = step(fsm, ebrake(True), 0.2)
    assert step(stopped, RightOfWay(granted=False, reason="x"), 0.3) == (stopped, [])


def test_a_yielding_vehicle_ignores_planner_statuses_and_never_stalls():
    fsm, _, trace = play([(1.0, RightOfWay(granted=False, reason="amr1 holds the way ahead")),
                          (1.1, status("no_feasible_trajectory")), (1.2, status(direction=-1)), (30.0, Tick())],
                         executing())
    assert trace == [YIELD] * 4 and fsm.hold == ""


def test_the_brake_stops_a_yielding_vehicle_and_its_release_asks_for_the_way_again():
    _, actions, trace = play([(1.0, RightOfWay(granted=False, reason="amr1 holds the way ahead")),
                              (2.0, ebrake(True)), (3.0, ebrake(False)),
                              (3.1, RightOfWay(granted=False, reason="amr1 holds the way ahead"))], executing())
    assert trace == [YIELD, EMERGENCY_STOP, FWD, YIELD]
    assert took(actions) == ["yield", "emergency", "released", "yield"]


@takes("yield_timeout")
def test_yielding_longer_than_the_timeout_fails():
    params = MissionParams(yield_timeout_s=20.0)
    fsm, actions, trace = play([(1.0, RightOfWay(granted=False, reason="amr1 holds the way ahead")),
                                (21.0, Tick()), (21.1, Tick())], executing(params=params), params)
    assert trace == [YIELD, YIELD, FAILED] and took(actions) == ["yield", "yield_timeout"]
    assert fsm.reason == "yielded for > 20 s: yielding: amr1 holds the way ahead"


# --- the table ----------------------------------------------------------------


def test_every_row_of_the_table_is_taken_by_a_test():
    assert sorted(set(TABLE) - _TAKEN) == []


def test_the_readme_shows_the_table_as_declared():
    from services.mission_manager import transitions

    assert transitions.main(["--check"]) == 0, "run: python -m services.mission_manager.transitions --write"


# --- determinism ------------------------------------------------------------

_EVENTS = st.sampled_from(
    [
        start_request(),
        MissionRequest(action="start", mission_id="m1", tasks=TASKS),
        MissionRequest(action="pause"),
        MissionRequest(action="resume"),
        MissionRequest(action="abort"),
        ok("m1-r1"),
        ok("m1-r2", 5, 15, direction=-1),
        ok("m1-r3"),
        PlanResult("m1-r1", ok=False, reason="blocked"),
        status(""),
        status("no_feasible_trajectory", pointer=6),
        status("stale_state"),
        status(done=True),
        status(done=True, route="m1-r2"),
        status(direction=-1, route="m1-r2"),
        ebrake(True),
        ebrake(False),
        PeerChange("local_planner", True),
        PeerChange("local_planner", False),
        Tick(),
    ]
)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 5.0), _EVENTS), max_size=40))
def test_same_events_give_the_same_states_and_actions(gaps_and_events):
    """Any event sequence: deterministic, only declared transitions (step raises otherwise), invariants hold."""
    t, events = 0.0, []
    for gap, event in gaps_and_events:
        t += gap
        events.append((t, event))
    first = play(events)
    second = play(events)
    assert first == second
    fsm = first[0]
    running = state_path(fsm) in (FWD, REV) or state_path(fsm) == REC or fsm.state == EMERGENCY_STOP
    assert planner_command(fsm).active == (running and fsm.route is not None)
    assert (fsm.phase != "") == (fsm.state == ACTIVE)
    assert 0.0 <= fsm.progress <= 1.0
    for change in of(StateChanged, first[1]):
        if change.transition:
            assert TABLE[change.transition].target.split("/")[0] == change.to_state.split("/")[0]


def test_a_recorded_sequence_replays_to_the_same_trace():
    events = [
        (0.0, start_request()),
        (0.2, ok("m1-r1")),
        (1.0, status(progress=0.2, pointer=3)),
        (2.0, ebrake(True)),
        (2.5, ebrake(False)),
        (3.0, status("no_feasible_trajectory", pointer=6)),
        (6.5, Tick()),
        (7.0, ok("m1-r2", 6, 15)),
        (8.0, status(progress=0.5, route="m1-r2")),
        (9.0, status(done=True, route="m1-r2")),
    ]
    _, _, trace = play(events)
    assert trace == [PLAN, FWD, FWD, EMERGENCY_STOP, FWD, FWD, REC, FWD, FWD, COMPLETED]
    assert play(events) == play(events)


def test_progress_after_a_replan_continues_from_where_it_was():
    fsm, _, _ = play(
        [
            (1.0, status(progress=0.4, pointer=6)),
            (2.0, status("no_feasible_trajectory", progress=0.4, pointer=6)),
            (5.5, Tick()),
            (6.0, ok("m1-r2", 6, 15)),
            (7.0, status(progress=0.5, route="m1-r2")),
        ],
        executing(),
    )
    assert fsm.progress == pytest.approx(0.4 + 0.6 * 0.5)


# --- route geometry and parameters -----------------------------------------


def test_waypoint_indices_are_nearest_forward_and_end_at_the_path_end():
    path = line_path(0, 10)  # x = 0, 1, ..., 10
    assert waypoint_indices(path.x, path.y, [Pose2D(2.2, 0.5), Pose2D(6.6, -1.0), Pose2D(9.0, 0.0)]) == (2, 7, 10)
    # a loop: the second visit of x = 0 comes after waypoint 1, not at index 0
    xs, ys = [0.0, 1.0, 2.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.1, 0.1]
    assert waypoint_indices(xs, ys, [Pose2D(2.0, 0.0), Pose2D(0.0, 0.0), Pose2D(5.0, 5.0)]) == (2, 4, 4)


def test_remaining_keeps_waypoints_ahead_of_the_pointer_and_always_the_last():
    assert remaining(WAYPOINTS, [1, 1, -1], (5, 10, 15), 5) == (tuple(WAYPOINTS[1:]), (1, -1))
    assert remaining(WAYPOINTS, [], (5, 10, 15), 4) == (tuple(WAYPOINTS), ())
    assert remaining(WAYPOINTS, [1, 1, -1], (5, 10, 15), 99) == ((WAYPOINTS[2],), (-1,))


@pytest.mark.parametrize(
    ("raw", "field"),
    [
        ({"wait_before_replan_s": -1.0}, "wait_before_replan_s"),
        ({"max_replans": 1000}, "max_replans"),
        ({"emergency_timeout_s": 0.0}, "emergency_timeout_s"),
        ({"execution_peers": ["recorder"]}, "execution_peers"),
        ({"peer_timeuot_s": 1.0}, "peer_timeuot_s"),
        ({"peer_return": "ignore"}, "peer_return"),
    ],
)
def test_bad_params_fail_loudly_naming_the_field(raw, field):
    with pytest.raises(ConfigError, match=field):
        decode_mapping(raw, MissionParams, "mission.toml")


# --- a restarted mission manager ------------------------------------------------


def restart(fsm: MissionFsm, saved_at_s: float, now_s: float):
    """What a restarted mission manager does with the snapshot it saved: a fresh FSM, the Restored event."""
    from services.mission_manager.core import Restored

    return step(MissionFsm(), Restored(snapshot=msgspec.json.decode(msgspec.json.encode(fsm), type=MissionFsm),
                                       saved_at_s=saved_at_s), now_s)


@takes("restored")
def test_a_restarted_mission_manager_plans_the_running_task_again_from_where_the_vehicle_is():
    fsm, _, _ = play([(1.0, status(progress=0.5, pointer=7)), (2.0, ebrake(True))], executing())
    assert fsm.state == EMERGENCY_STOP
    new, actions = restart(fsm, saved_at_s=2.5, now_s=900.0)  # another process: another clock
    assert state_path(new) == PLAN and took(actions) == ["restored"] and "restored after a restart" in new.reason
    (plan,) = of(RequestPlan, actions)
    assert plan.waypoints == tuple(WAYPOINTS[1:]) and plan.route_id == "m1-r2"  # route ids still never repeat
    assert not new.ebrake and new.peers_alive == () and new.replans == 0 and new.progress == fsm.progress
    new, actions = step(new, ok("m1-r2", 7, 15), 900.2)
    assert state_path(new) == FWD and took(actions) == ["planned"]


@takes("restored_paused")
def test_a_restored_paused_mission_stays_paused_and_resumes_on_its_route():
    fsm, _ = step(executing(), MissionRequest(action="pause"), 1.0)
    new, actions = restart(fsm, 1.0, 50.0)
    assert new.state == PAUSED and took(actions) == ["restored_paused"] and not planner_command(new).active
    new, _ = step(new, MissionRequest(action="resume"), 51.0)
    assert state_path(new) == FWD and planner_command(new).route_id == "m1-r1"


@takes("restored_waiting")
def test_a_restored_wait_stands_out_what_it_had_left():
    start = MissionRequest(action="start", tasks=[MissionTask(kind="wait", duration_s=10.0)])
    fsm, _, _ = play([(0.0, start), (4.0, Tick())])
    new, actions = restart(fsm, saved_at_s=4.0, now_s=100.0)
    assert state_path(new) == STAND and took(actions) == ["restored_waiting"]
    _, _, trace = play([(105.9, Tick()), (106.0, Tick())], new)
    assert trace == [STAND, COMPLETED]


def test_an_ended_mission_is_not_resumed_and_a_loaded_one_is_kept():
    fsm, _, _ = play([(1.0, status(done=True))], executing())
    fsm, _ = step(fsm, start_request(action="load", mission_id="next"), 2.0)
    new, actions = restart(fsm, 2.0, 10.0)
    assert new.state == IDLE and new.loaded.mission_id == "next" and actions == []


def test_a_snapshot_never_overwrites_a_running_mission():
    from services.mission_manager.core import Restored

    busy = executing()
    assert step(busy, Restored(snapshot=MissionFsm(), saved_at_s=0.0), 1.0) == (busy, [])
