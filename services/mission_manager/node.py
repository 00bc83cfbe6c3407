"""The mission manager node: events in, the FSM stepped, the messages to send out, written once.

The Zenoh shell (service.py) feeds it from its subscriptions, queryables, tick
loop and plan worker; the closed-loop evaluator feeds it in lockstep and
answers its plan requests at once (docs/design.md, "One node per service").
The node turns the FSM's actions into wire messages and builds the plan
request a RequestPlan stands for, and turns the global planner's reply (or
the failure to get one) back into the FSM's PlanResult.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from common.clock import Stamper, now_ns
from common.scenario import Mission, Scenario
from common.schemas import (
    MissionReply,
    MissionRequest,
    MissionState,
    MissionTask,
    PlannerCommand,
    PlanReply,
    PlanRequest,
    Pose2D,
    VehicleState,
)
from services.mission_manager.core import (
    CommandPlanner,
    Event,
    MissionFsm,
    MissionParams,
    PlanResult,
    RequestPlan,
    StateChanged,
    current_task,
    planner_command,
    step,
    substate,
)


@dataclass
class MissionOutput:
    """What one event asks the shell to do, in the FSM's order."""

    changes: list[StateChanged] = field(default_factory=list)  # for the log
    messages: list[PlannerCommand | MissionState] = field(default_factory=list)  # to publish, in order
    plans: list[RequestPlan] = field(default_factory=list)  # to ask the global planner for
    reply: MissionReply | None = None  # the answer to a MissionRequest


def scenario_mission(scenario: Scenario, mission_id: str = "", action: str = "start") -> MissionRequest:
    """The scenario's mission as a start (or load) request (mission id: the scenario's name unless given)."""
    return mission_request(scenario.mission, mission_id or scenario.name, action)


def mission_request(mission: Mission, mission_id: str, action: str = "start") -> MissionRequest:
    """A scenario or mission file's `[mission]` table as a request: its tasks (a plain route is one)."""
    tasks = [
        MissionTask(kind=t.kind, waypoints=[_pose(w) for w in t.waypoints], directions=list(t.directions),
                    context=t.context, strategy=t.strategy, implement_width_m=t.implement_width_m,
                    headland_m=t.headland_m, duration_s=t.duration_s, name=t.name)
        for t in mission.task_list()
    ]
    return MissionRequest(action=action, mission_id=mission_id, context=mission.context, tasks=tasks)


def _pose(w: list[float]) -> Pose2D:
    return Pose2D(x=w[0], y=w[1], psi=w[2] if len(w) == 3 else None)


def plan_request(vehicle: str, job: RequestPlan, state: VehicleState) -> PlanRequest:
    """The global planner query for a RequestPlan, starting from the latest localization."""
    return PlanRequest(vehicle=vehicle, route_id=job.route_id, start=Pose2D(x=state.x, y=state.y, psi=state.psi),
                       waypoints=list(job.waypoints), strategy=job.strategy, directions=list(job.directions),
                       avoid=list(job.avoid), implement_width_m=job.implement_width_m, headland_m=job.headland_m)


def plan_result(job: RequestPlan, reply: PlanReply | None, error: str = "") -> PlanResult:
    """The FSM's event for a plan reply; no reply (`error` says why) is a failed plan."""
    if reply is None:
        return PlanResult(job.route_id, ok=False, reason=error)
    return PlanResult(job.route_id, ok=reply.ok, reason=reply.reason, path=reply.path)


class MissionNode:
    """One vehicle's mission FSM and the messages it sends."""

    def __init__(self, vehicle: str, params: MissionParams, clock: Callable[[], int] = now_ns) -> None:
        self.vehicle = vehicle
        self.params = params
        self.fsm = MissionFsm()
        self.stamp_command = Stamper(vehicle, clock)
        self.stamp_state = Stamper(vehicle, clock)

    def handle(self, event: Event, now_s: float) -> MissionOutput:
        self.fsm, actions = step(self.fsm, event, now_s, self.params)
        out = MissionOutput()
        for action in actions:
            match action:
                case StateChanged():
                    out.changes.append(action)
                    out.messages.append(self.state_msg())
                case CommandPlanner():
                    out.messages.append(self.command_msg(action))
                case RequestPlan():
                    out.plans.append(action)
                case MissionReply():
                    out.reply = action
        return out

    def heartbeat(self) -> list[PlannerCommand | MissionState]:
        """The planner command and the mission state as they stand (sent at start and at 2 Hz)."""
        return [self.command_msg(planner_command(self.fsm)), self.state_msg()]

    def command_msg(self, command: CommandPlanner) -> PlannerCommand:
        return PlannerCommand(header=self.stamp_command.header(), active=command.active, context=command.context,
                              route_id=command.route_id, mission_id=command.mission_id)

    def state_msg(self) -> MissionState:
        fsm = self.fsm
        task = current_task(fsm)
        return MissionState(header=self.stamp_state.header(), state=fsm.state, substate=substate(fsm),
                            mission_id=fsm.mission.mission_id if fsm.mission else "", reason=fsm.reason,
                            progress=fsm.progress, task_index=fsm.task_index,
                            task_count=len(fsm.mission.tasks) if fsm.mission else 0,
                            task_kind=task.kind if task else "", transition=fsm.transition, hold=fsm.hold)
