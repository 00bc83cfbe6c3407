"""A launched process dies with its launcher, even when the launcher is SIGKILLed.

The launcher (deploy/launcher.py) names its pid in `STEERSTACK_PARENT_PID`
for every child. A child calls `tie_to_launcher` first thing: it asks the
kernel for SIGTERM when its parent goes (Linux `prctl(PR_SET_PDEATHSIG)`),
so it stops the way a Ctrl-C'd launcher would stop it. Then it checks that
its parent is still that pid: a launcher that died between the fork and the
prctl sends nothing, so the child exits at once instead of running orphaned.
A thread then watches the parent: once it is gone, the orderly stop gets
`ORPHAN_GRACE_S` and the process exits regardless (closing a session whose
router died with the launcher can block well past that).

The kernel sends the signal when the *thread* that forked the child exits, so
the launcher forks every child from one thread that lives as long as it does.
A process started by hand (no variable) is left alone. Elsewhere than Linux
there is no such signal: the child logs that and carries on.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import MutableMapping

PARENT_PID_ENV = "STEERSTACK_PARENT_PID"
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
PARENT_GONE_EXIT_CODE = 1
# After the launcher is gone the orderly stop (sessions closed, the recorder's file finished) gets this long;
# then the process exits regardless: closing a Zenoh session whose router died with the launcher can hang.
ORPHAN_GRACE_S = 2.5  # a clean-clone run once saw the orderly stop not begin within 1.2 s on two busy cores
POLL_S = 0.1


def parent_pid_env() -> dict[str, str]:
    """The environment entry the launcher gives each child: its own pid."""
    return {PARENT_PID_ENV: str(os.getpid())}


def arm_parent_death_signal(sig: int = signal.SIGTERM) -> None:
    """Linux: have the kernel send `sig` to this process when its parent thread exits."""
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, f"prctl(PR_SET_PDEATHSIG): {os.strerror(err)}")


def tie_to_launcher(log, environ: MutableMapping[str, str] = os.environ) -> None:
    """Die with the launcher named in the environment; exit now if it is already gone.

    The variable is removed so that processes this one starts do not take
    the launcher for their own parent.
    """
    raw = environ.pop(PARENT_PID_ENV, None)
    if raw is None:
        return
    try:
        parent = int(raw)
    except ValueError:
        raise SystemExit(f"{PARENT_PID_ENV}={raw!r} is not a process id (the launcher sets it to its pid)") from None
    if sys.platform != "linux":
        log.warning("lifeline_unavailable", platform=sys.platform,
                    why="no parent-death signal here: this process outlives a killed launcher")
        return
    arm_parent_death_signal(signal.SIGTERM)
    if os.getppid() != parent:
        log.error("launcher_gone", launcher_pid=parent, parent_pid=os.getppid())
        raise SystemExit(PARENT_GONE_EXIT_CODE)
    threading.Thread(target=_exit_when_orphaned, args=(parent, log), name="lifeline", daemon=True).start()


def _exit_when_orphaned(parent: int, log) -> None:
    """The SIGTERM starts the orderly stop; this bounds it: gone at most ORPHAN_GRACE_S after the launcher."""
    while os.getppid() == parent:
        time.sleep(POLL_S)
    time.sleep(ORPHAN_GRACE_S)
    log.error("orphan_exit", launcher_pid=parent, grace_s=ORPHAN_GRACE_S)
    os._exit(PARENT_GONE_EXIT_CODE)
