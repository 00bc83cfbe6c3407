"""How the launcher asks the kernel to schedule a process (a descriptor's `scheduling`).

On two shared cores a safety message (the e-brake: threat -> router -> local planner -> vehicle) waits
behind whatever else is runnable: the recorder decoding a tile, the mission manager, the viewer. A vehicle
computer gives its safety loop real-time priority for that reason; so does the launcher:

- `realtime`: SCHED_RR at priority REALTIME_PRIORITY, low in the 1..99 range: above every normal process,
  below the kernel's own threads. Round-robin, not FIFO, so two such processes share a core. The shipped
  descriptors give it to the safety loop's services (vehicle_sim, threat, local_planner): the e-brake's
  worst live latency was 1.6 ms over 20 edges with it, 7.3 ms over 10 with `high`.
- `high`: nice HIGH_NICE (-10): about ten times a normal process's share of the fair scheduler, and it
  preempts a normal one when it wakes, yet nothing it does can starve the rest. The router's default: the
  e-brake does not need it at `realtime` (peers link directly; the worst live latency was 1.56 ms over 10
  edges with the router at `high`), and where real time is not needed the policy that cannot starve the
  rest is the safer one.

Before it stops anything the launcher puts every thread of every child back to SCHED_OTHER (`demote`): a
thread that spins while its session closes would otherwise keep its core from every normal process.
- `background`: nice BACKGROUND_NICE (the recorder: it must hear everything, but a message it receives a
  few milliseconds later loses nothing: log times come from the message's arrival, stamps from its header).
- `normal`: left as started.

The policy is set on the child's pid right after it is started, before its interpreter has started a
thread; threads it starts later (Zenoh's runtime, timers) inherit it. Without the privilege (not root, no
CAP_SYS_NICE, a container that forbids it) the process runs unchanged and the launcher logs why.
"""

from __future__ import annotations

import os

POLICIES = ("normal", "high", "realtime", "background")
REALTIME_PRIORITY = 10
HIGH_NICE = -10
BACKGROUND_NICE = 10
FALLBACK_NICE = -10  # realtime refused: at least ahead of the normal processes, if nice may go negative


def apply(pid: int, policy: str) -> str:
    """Set `policy` on process `pid`; '' when applied, else what was refused and what was done instead."""
    if policy not in POLICIES:
        raise ValueError(f"scheduling {policy!r} must be one of {POLICIES}")
    if policy == "normal":
        return ""
    if policy in ("background", "high"):
        nice = BACKGROUND_NICE if policy == "background" else HIGH_NICE
        try:
            os.setpriority(os.PRIO_PROCESS, pid, nice)
        except OSError as exc:
            return f"nice {nice} refused ({exc.strerror}): runs at normal priority"
        return ""
    try:
        os.sched_setscheduler(pid, os.SCHED_RR, os.sched_param(REALTIME_PRIORITY))
        return ""
    except (OSError, AttributeError) as exc:  # AttributeError: not Linux
        why = getattr(exc, "strerror", None) or str(exc)
    try:
        os.setpriority(os.PRIO_PROCESS, pid, FALLBACK_NICE)
        return f"SCHED_RR refused ({why}): nice {FALLBACK_NICE} instead"
    except OSError as exc:
        return f"SCHED_RR refused ({why}), nice {FALLBACK_NICE} refused ({exc.strerror}): runs at normal priority"


def demote(pid: int) -> None:
    """Every thread of `pid` back to SCHED_OTHER (its nice value kept); a thread already gone is skipped."""
    try:
        tids = [int(t) for t in os.listdir(f"/proc/{pid}/task")]
    except OSError:
        return
    for tid in tids:
        try:
            if os.sched_getscheduler(tid) != os.SCHED_OTHER:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass


def current(pid: int) -> str:
    """The policy `pid` runs under, as the launcher names them (for tests and `steerstack launch` output)."""
    if os.sched_getscheduler(pid) == os.SCHED_RR:
        return "realtime"
    nice = os.getpriority(os.PRIO_PROCESS, pid)
    return "background" if nice > 0 else "high" if nice < 0 else "normal"
