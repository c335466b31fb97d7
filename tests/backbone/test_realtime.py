"""shared.realtime: SCHED_FIFO from one setting, inherited by the threads started afterwards, a clear
report (never an exception) when the host does not permit it."""

from __future__ import annotations

import logging
import os
import threading

import pytest

from shared import realtime
from shared.realtime import permitted, set_realtime


def _in_thread(fn):
    """Run fn on a fresh thread (the test process's own threads keep their scheduling) and return its result."""
    out: dict = {}

    def run() -> None:
        try:
            out["value"] = fn()
        except BaseException as exc:  # noqa: BLE001 - handed back to the test
            out["error"] = exc

    t = threading.Thread(target=run)
    t.start()
    t.join(10)
    if "error" in out:
        raise out["error"]
    return out["value"]


def test_priority_zero_leaves_the_normal_scheduler():
    report = _in_thread(lambda: set_realtime(0))
    assert report == {"requested": 0, "policy": "SCHED_OTHER", "priority": 0}


@pytest.mark.parametrize("priority", [-1, 100])
def test_a_priority_outside_0_to_99_is_refused(priority):
    with pytest.raises(ValueError, match="0 \\(off\\) to 99"):
        set_realtime(priority)


@pytest.mark.skipif(not permitted(), reason="this host grants no SCHED_FIFO (no CAP_SYS_NICE, no rtprio limit)")
def test_the_thread_and_the_threads_it_starts_afterwards_run_sched_fifo():
    def switch_and_spawn():
        report = set_realtime(7, "test")
        child: dict = {}
        t = threading.Thread(target=lambda: child.update(policy=os.sched_getscheduler(0), prio=os.sched_getparam(0).sched_priority))
        t.start()
        t.join(5)
        return report, child

    report, child = _in_thread(switch_and_spawn)
    assert report == {"requested": 7, "policy": "SCHED_FIFO", "priority": 7}
    assert child == {"policy": os.SCHED_FIFO, "prio": 7}
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the caller's own thread only, not the process


def _refuse(*_):
    raise PermissionError(1, "Operation not permitted")


def test_without_permission_it_warns_and_reports_the_normal_scheduler(monkeypatch, caplog):
    monkeypatch.setattr(realtime.os, "sched_setscheduler", _refuse)
    with caplog.at_level(logging.WARNING, logger="mimic.realtime"):
        report = _in_thread(lambda: set_realtime(30, "balance-control"))
    assert report["requested"] == 30 and report["policy"] == "SCHED_OTHER" and report["priority"] == 0
    assert "Operation not permitted" in report["error"]
    assert [r.getMessage() for r in caplog.records if "balance-control" in r.getMessage() and "CAP_SYS_NICE" in r.getMessage()]


def test_permitted_says_what_set_realtime_gets(monkeypatch):
    got = _in_thread(lambda: set_realtime(3))["policy"]
    assert permitted(3) == (got == "SCHED_FIFO")
    monkeypatch.setattr(realtime.os, "sched_setscheduler", _refuse)
    assert permitted(3) is False
