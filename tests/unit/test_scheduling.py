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


def test_normal_leaves_the_process_alone(child):
    assert scheduling.apply(child, "normal") == ""
    assert scheduling.current(child) == "normal"


def test_an_unknown_policy_is_a_clear_error():
    with pytest.raises(ValueError, match="must be one of"):
        scheduling.apply(os.getpid(), "turbo")
    with pytest.raises(ValueError, match=r"process 'threat': scheduling 'turbo' must be one of"):
        ProcessSpec(name="threat", scheduling="turbo")
