"""What `mimic reach` prints for a goal's events, whatever order its two topics deliver them in."""

from __future__ import annotations

import argparse
import queue

import numpy as np

from shared.cli import build_parser
from shared.cli.reach import NOT_REACHED, REACHED, _follow
from shared.messages import GoalStatus, JointWaypoints
from shared.robots.jaco2 import JACO2_JOINTS

TARGET = np.array([0.35, 0.40, 0.30])
ARGS = argparse.Namespace(timeout=5.0, tolerance=0.01)


class _Events:
    """A follower whose events are given up front and that measures no arm state."""

    def __init__(self, *events) -> None:
        self.events: queue.Queue = queue.Queue()
        for e in events:
            self.events.put(e)

    def state_after(self, t: float, timeout_s: float):
        return None


def _waypoints() -> JointWaypoints:
    return JointWaypoints.build(source="policy-inference", goal_id="g", names=JACO2_JOINTS,
                                waypoints=tuple(np.zeros(18).tolist()), goal_base=tuple(TARGET.tolist()),
                                predicted_error_m=0.004, rules={})


def _status(state: str, reason: str, **extra) -> GoalStatus:
    return GoalStatus.build(source="trajectory-planning", goal_id="g", state=state, reason=reason, **extra)


def test_the_plan_line_comes_before_the_timing_line_when_the_timing_arrives_first(capsys):
    follower = _Events(_status("planned", "3 waypoints timed"), _waypoints(), _status("executing", "streaming"),
                       _status("succeeded", "at rest", error_m=0.002, duration_s=1.0))
    assert _follow(follower, TARGET, ARGS) == REACHED
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("planned by policy-inference") and lines[1].startswith("timed by trajectory-planning"), lines
    assert lines[2].startswith("executing")


def test_a_preempted_goal_prints_no_mid_motion_error_as_final(capsys):
    follower = _Events(_waypoints(), _status("planned", "timed"), _status("executing", "streaming"),
                       _status("failed", "preempted by goal h"))
    assert _follow(follower, TARGET, ARGS) == NOT_REACHED
    out = capsys.readouterr().out
    assert "final end-effector error" not in out and "another goal took over" in out


def test_the_help_gives_the_exit_codes_of_no_router_and_of_ctrl_c():
    text = " ".join(build_parser()._subparsers._group_actions[0].choices["reach"].format_help().split())
    assert "no router at --router" in text and "130 interrupted" in text


def test_the_planners_notes_follow_the_plan_line(capsys):
    note = "the goal is outside the region the policy was trained on (radius 0.45–0.78 m ...): expect a larger error"
    follower = _Events(_waypoints().model_copy(update={"notes": (note,)}), _status("planned", "timed"),
                       _status("executing", "streaming"), _status("succeeded", "at rest", error_m=0.002, duration_s=1.0))
    assert _follow(follower, TARGET, ARGS) == REACHED
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("planned by") and lines[1] == f"  note: {note}", lines
