"""The launcher's scheduling policies (deploy/scheduling.py) on a real child process."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from deploy import scheduling
from deploy.descriptor import ProcessSpec


@pytest.fixture
def child():
    p = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    yield p.pid
    p.kill()
    p.wait()


def test_background_is_nice_10(child):
    assert scheduling.apply(child, "background") == ""
    assert os.getpriority(os.PRIO_PROCESS, child) == scheduling.BACKGROUND_NICE
    assert scheduling.current(child) == "background"


def test_realtime_is_round_robin_or_says_what_it_did_instead(child):
    refused = scheduling.apply(child, "realtime")
    if refused:  # no privilege here: the fallback is named, the child still runs
        assert "SCHED_RR refused" in refused
    else:
        assert os.sched_getscheduler(child) == os.SCHED_RR
        assert os.sched_getparam(child).sched_priority == scheduling.REALTIME_PRIORITY
        assert scheduling.current(child) == "realtime"


def test_high_is_nice_minus_10_or_says_what_it_did_instead(child):
    refused = scheduling.apply(child, "high")
    if refused:
        assert "nice -10 refused" in refused
    else:
        assert os.getpriority(os.PRIO_PROCESS, child) == scheduling.HIGH_NICE
        assert scheduling.current(child) == "high"


def test_normal_leaves_the_process_alone(child):
    assert scheduling.apply(child, "normal") == ""
    assert scheduling.current(child) == "normal"


def test_an_unknown_policy_is_a_clear_error():
    with pytest.raises(ValueError, match="must be one of"):
        scheduling.apply(os.getpid(), "turbo")
    with pytest.raises(ValueError, match=r"process 'threat': scheduling 'turbo' must be one of"):
        ProcessSpec(name="threat", scheduling="turbo")


def test_demote_puts_every_thread_back_to_the_normal_policy():
    code = "import threading, time; [threading.Thread(target=time.sleep, args=(30,), daemon=True).start() for _ in range(3)]; time.sleep(30)"
    p = subprocess.Popen([sys.executable, "-c", code])
    try:
        import time
        time.sleep(0.5)  # its threads are up
        if scheduling.apply(p.pid, "realtime"):
            pytest.skip("no privilege for SCHED_RR here")
        for tid in os.listdir(f"/proc/{p.pid}/task"):  # threads started after the policy inherit it; set them all
            os.sched_setscheduler(int(tid), os.SCHED_RR, os.sched_param(scheduling.REALTIME_PRIORITY))
        scheduling.demote(p.pid)
        assert all(os.sched_getscheduler(int(t)) == os.SCHED_OTHER for t in os.listdir(f"/proc/{p.pid}/task"))
    finally:
        p.kill()
        p.wait()
