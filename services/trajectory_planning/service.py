"""trajectory-planning on the bus: the policy's waypoints and the Jaco2 state in; trajectory, 100 Hz setpoints, status out.

Each accepted ``jaco2/waypoints`` is timed from the arm's measured state (or, when a motion is in
progress, from the setpoint being streamed, so the command stays continuous) by `planner.py`:
a C² spline through the waypoints stretched into the Jaco2 speed limits and the chosen
acceleration/jerk limits, with Ruckig state-to-state problems for its first and last section (and
for every section when the spline does not fit: counted in health as ``planner_fallbacks``). Not
TOPP-RA, because Kinova's velocity loop wants jerk-limited setpoints whose velocity is the derivative
of their position, which TOPP-RA's piecewise-constant acceleration does not give, and because this
times 20 waypoints ~40× faster (planner.py, scripts/bench_planning.py). The sampled trajectory is published on
``jaco2/trajectory`` and streamed on ``jaco2/command`` every 10 ms (positions and velocities of
the same sample); after the last sample the final setpoint is held until the measured arm is at
rest, then the end-effector error is measured by forward kinematics of the measured joints.

``jaco2/goal_status`` follows each goal: "planned" (trajectory duration), "executing" (first
setpoint sent), then "succeeded"/"failed" with the measured error and duration, "failed" when a
newer goal preempts it, or "rejected" with the reason (waypoints beyond the joint limits, jumps,
wrong joints, no fresh joint state, undecodable payload), counted by reason in health.

The ``cancel`` request (body ``{"goal_id": ...}``; what ``mimic reach`` sends on Ctrl-C or at its
timeout) stops that goal's motion: from the setpoint in progress the arm brakes to rest on the
shortest jerk-limited trajectory (`TrajectoryPlanner.stop`), and the goal ends "failed" with a reason
starting "cancelled" once the arm is at rest. A goal cancelled before its waypoints arrive (still
being planned by policy-inference) is rejected with reason "cancelled" when they do (within
CANCEL_HOLD_S; once: a later goal of the same id is a new goal). A cancel of a goal that has ended
changes nothing (``"was": "ended"``). A goal whose sender holds the liveliness token
``<root>/client/reach/<goal_id>`` (``mimic reach`` does) is cancelled the same way when the token
goes: the sender was killed or lost its link.
Nothing here imports torch (tests/planning/test_planning_service.py checks it).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter, deque

import numpy as np
import zenoh

from services.trajectory_planning.contract import CONTRACT, Settings
from services.trajectory_planning.execution import Execution, MeasuredState, SettleSettings, Tick
from services.trajectory_planning.planner import TrajectoryPlanner
from services.trajectory_planning.validate import ValidationSettings, WaypointError
from shared import codec
from shared.bus import Node
from shared.errors import RequestError, SolverError
from shared.messages import JointWaypoints, RobotState
from shared.robots.jaco2 import JACO2_JOINTS, Jaco2Kinematics
from shared.service import service_node

log = logging.getLogger("mimic.trajectory-planning")
CANCEL_HOLD_S = 30.0  # a goal cancelled before its waypoints: they are refused if they come within this long
FINISHED_KEPT = 256  # ids of goals that ended, so a late cancel of one is told so (and blocks nothing)



def in_joint_order(names: tuple[str, ...], values: np.ndarray, extra_ok: bool = False) -> np.ndarray:
    """Columns of `values` (…, len(names)) reordered to joint_1..joint_6 (others dropped when `extra_ok`).

    Raises:
        WaypointError: reason "shape" when the names are not the six arm joints (or lack one, with `extra_ok`).
    """
    missing = [n for n in JACO2_JOINTS if n not in names]
    if missing or (not extra_ok and len(names) != len(JACO2_JOINTS)):
        raise WaypointError("shape", f"need exactly the arm joints {', '.join(JACO2_JOINTS)}; got {', '.join(names)}")
    return values[..., [names.index(n) for n in JACO2_JOINTS]]


class TrajectoryPlanning:
    """Plans each goal's waypoints, streams the active one, reports every goal's fate."""

    def __init__(self, node: Node, settings: Settings) -> None:
        self.node, self.settings = node, settings
        self.planner = TrajectoryPlanner(validation=ValidationSettings(max_step_rad=settings.max_step_rad))
        warm_s = self.planner.warm_up()  # the compiled kernels, before the node reports ready
        log.info("planner kernels ready in %.2f s", warm_s)
        self.kinematics = Jaco2Kinematics()
        self.settle = SettleSettings(settings.settle_velocity_rad_s, settings.settle_timeout_s)
        self.trajectory = node.publisher("jaco2/trajectory")
        self.command = node.publisher("jaco2/command")
        self.status = node.publisher("jaco2/goal_status")
        self.waypoints_key = node.keys.topic("jaco2/waypoints")
        # Re-entrant: a tick (setpoint + status) and a preemption (swap + the old goal's final status)
        # each run whole under it, so a preempted goal never gets a second final status or setpoint.
        self._lock = threading.RLock()
        self._state: MeasuredState | None = None
        self._active: Execution | None = None
        self._goals: dict[str, tuple[dict[str, bool], float]] = {}  # goal id -> (its rules, origin stamp [s])
        self._reasons: Counter[str] = Counter()
        self._cancelled: dict[str, float] = {}  # goal id -> when it was cancelled before its waypoints came
        self._ended: deque[str] = deque(maxlen=FINISHED_KEPT)  # ids of goals that ended (any final state)
        self._stopping: set[str] = set()  # ids whose motion is braking to rest after a cancel
        self._watch = None  # the liveliness subscriber on the running goal's client token, if it has one
        node.detail["rejected_waypoints"] = {}
        node.detail["planner_fallbacks"] = 0  # plans made with Ruckig sections throughout (the spline did not fit)
        node.detail["active_goal"] = None

    # -- inputs ---------------------------------------------------------------------------------
    def on_state(self, message: RobotState) -> None:
        if message.robot != "jaco2":
            self.node.reject(self.node.keys.topic("jaco2/state"), f"state of robot {message.robot!r}, expected 'jaco2'")
            return
        try:
            names = message.names
            q = in_joint_order(names, np.asarray(message.positions), extra_ok=True)  # a state may list the fingers too
            v = in_joint_order(names, np.asarray(message.velocities), extra_ok=True)
        except (WaypointError, IndexError) as exc:
            self.node.reject(self.node.keys.topic("jaco2/state"), f"jaco2 state: {exc}")
            return
        with self._lock:
            self._state = MeasuredState(time.monotonic(), q, v)

    def on_garbage(self, payload: bytes, reason: str) -> None:
        """Undecodable waypoints (already counted by the node): answer the goal when its id is readable."""
        self._rejected(codec.peek_str(payload, "goal_id"), "malformed", f"malformed: {reason}", None)

    def on_waypoints(self, message: JointWaypoints) -> None:
        # Planned under the lock (≈ 1 ms): a motion in progress cannot advance between the setpoint the
        # new plan starts from and the switch to it.
        with self._lock:
            accepted = self._plan(message)
        if accepted:  # outside the lock: the lookup is a round trip to the router, the loop must not wait on it
            self._watch_client(message.goal_id)

    def _plan(self, message: JointWaypoints) -> bool:
        """Plan and start the goal; False when its waypoints were refused."""
        origin = message.header.origin_stamp_s
        with self._lock:
            now = time.monotonic()
            self._cancelled = {g: t for g, t in self._cancelled.items() if now - t <= CANCEL_HOLD_S}
            cancelled = self._cancelled.pop(message.goal_id, None) is not None  # refuses these waypoints once
        if cancelled:  # a valid message its sender no longer wants: counted under rejected_waypoints, not as bad input
            log.info("goal %s: cancelled before its waypoints arrived; they are refused", message.goal_id)
            self._rejected(message.goal_id, "cancelled", "cancelled: the goal was cancelled before its waypoints arrived; "
                           "the arm was not moved", origin)
            return False
        try:
            waypoints = in_joint_order(message.names, message.matrix())
            start, how, continuing = self._start_state()
            trajectory = self.planner.plan(waypoints, start.positions, start.velocities, start.accelerations)
            self.node.detail["planner_fallbacks"] = self.planner.fallbacks
        except WaypointError as exc:
            self.node.reject(self.waypoints_key, f"goal {message.goal_id}: {exc}")
            self._rejected(message.goal_id, exc.reason, str(exc), origin)
            return False
        except SolverError as exc:
            self.node.error(f"goal {message.goal_id}: planner failed: {exc}")
            self._rejected(message.goal_id, "solver", str(exc), origin)
            return False
        self.trajectory.send(
            origin_stamp_s=origin, goal_id=message.goal_id, names=JACO2_JOINTS,
            times_s=tuple(trajectory.times_s.tolist()), positions=tuple(trajectory.positions.ravel().tolist()),
            velocities=tuple(trajectory.velocities.ravel().tolist()),
        )
        self.status.send(
            origin_stamp_s=origin, goal_id=message.goal_id, state="planned", duration_s=trajectory.duration_s,
            reason=f"{len(message.matrix())} waypoints timed into {len(trajectory.times_s)} samples "
                   f"({trajectory.duration_s:.2f} s) from {how}",
            rules=message.rules,
        )
        previous = self._active
        self._active = Execution(message.goal_id, trajectory, np.asarray(message.goal_base), message.tolerance_m,
                                 self.kinematics, self.settle, first_sent=continuing)
        self._goals[message.goal_id] = (dict(message.rules), origin)
        self.node.detail["active_goal"] = message.goal_id
        if previous is not None and not previous.done:
            self._finish(previous, "failed", f"preempted by goal {message.goal_id}", None, None)
        return True

    def _watch_client(self, goal_id: str) -> None:
        """A goal whose sender holds the token ``<root>/client/reach/<goal_id>`` (``mimic reach``) is
        cancelled when the token goes: the sender was killed or lost its link, and nobody follows the
        motion any more. A goal put without a token (the zenoh CLI, a script) runs to its end."""
        key = self.node.keys.client_token("reach", goal_id)
        liveliness = self.node.session.liveliness()

        def on_token(sample) -> None:
            if sample.kind == zenoh.SampleKind.DELETE:
                with self._lock:
                    active = self._active
                    running = active is not None and active.goal_id == goal_id and not active.done
                if running and goal_id not in self._stopping:
                    log.info("goal %s: its client is gone; cancelling it", goal_id)
                    self.cancel({"goal_id": goal_id})

        watch = liveliness.declare_subscriber(key, on_token)  # before the lookup: a token gone in between is seen
        if not any(r.ok for r in liveliness.get(key, timeout=1.0)):
            watch.undeclare()  # no client follows this goal
            watch = None
        with self._lock:
            old, self._watch = self._watch, watch
        if old is not None:
            old.undeclare()  # one goal runs at a time: the previous goal's watch is done with

    def cancel(self, body: dict) -> dict:
        """The ``cancel`` request: stop ``body["goal_id"]``'s motion (see the module docstring).

        Returns what was done: ``{"goal_id", "was": "executing" | "pending" | "ended", "stop_s"}`` (stop_s: how long
        the arm takes to come to rest, None when it had not moved).

        Raises:
            RequestError: the body names no goal id.
        """
        goal_id = body.get("goal_id")
        if not isinstance(goal_id, str) or not goal_id:
            raise RequestError(f"cancel needs a body {{\"goal_id\": \"...\"}}; got {body!r}")
        with self._lock:
            active = self._active
            if active is None or active.goal_id != goal_id or active.done:
                if goal_id in self._ended:  # over already: nothing to stop, and a new goal of that id is a new goal
                    return {"goal_id": goal_id, "was": "ended", "stop_s": None}
                # not here yet (policy-inference is planning it): its waypoints are refused if they come soon
                self._cancelled[goal_id] = time.monotonic()
                return {"goal_id": goal_id, "was": "pending", "stop_s": None}
            self._stopping.add(goal_id)
            if active.last is None:  # planned, no setpoint sent yet: nothing moves
                self._active = None
                self.node.detail["active_goal"] = None
                self._finish(active, "failed", "cancelled before its first setpoint; the arm was not moved", None, None)
                return {"goal_id": goal_id, "was": "executing", "stop_s": None}
            sp = active.last
            stop = self.planner.stop(sp.position, sp.velocity, sp.acceleration)
            self._active = Execution(goal_id, stop, active.goal_base, active.tolerance_m, self.kinematics, self.settle,
                                     first_sent=True)
            log.info("goal %s cancelled: braking to rest in %.2f s", goal_id, stop.duration_s)
            return {"goal_id": goal_id, "was": "executing", "stop_s": stop.duration_s}

    # -- helpers --------------------------------------------------------------------------------
    def _start_state(self) -> tuple[MeasuredState, str, bool]:
        """Where a new plan starts (and whether from the setpoint in progress, else a fresh measured state)."""
        with self._lock:
            active, state = self._active, self._state
        if active is not None and not active.done and active.last is not None:
            sp = active.last
            return (MeasuredState(time.monotonic(), sp.position, sp.velocity, sp.acceleration),
                    f"the setpoint of goal {active.goal_id} in progress", True)
        if state is None:
            raise WaypointError("state", "no jaco2/state received yet; is simulation-jaco2 (or the arm) running?")
        age = time.monotonic() - state.received_s
        if age > self.settings.state_max_age_s:
            raise WaypointError("state", f"the last jaco2/state is {age:.2f} s old (at most {self.settings.state_max_age_s} s)")
        return state, "the measured joint state", False

    def _rejected(self, goal_id: str | None, reason: str, detail: str, origin: float | None) -> None:
        with self._lock:
            self._reasons[reason] += 1
            self.node.detail["rejected_waypoints"] = dict(self._reasons)
        if goal_id is not None:
            self.status.send(origin_stamp_s=origin, goal_id=goal_id, state="rejected", reason=detail)

    def _finish(self, execution: Execution, state: str, reason: str, error: float | None, duration: float | None) -> None:
        with self._lock:
            self._ended.append(execution.goal_id)
            rules, origin = self._goals.pop(execution.goal_id, ({}, None))
            if execution.goal_id in self._stopping:
                self._stopping.discard(execution.goal_id)
                if not reason.startswith("cancelled"):
                    state, reason = "failed", f"cancelled: the arm braked to rest in {duration or 0.0:.2f} s; {reason}"
        self.status.send(origin_stamp_s=origin, goal_id=execution.goal_id, state=state, reason=reason, error_m=error,
                         duration_s=duration, rules=rules)

    # -- the 100 Hz loop ------------------------------------------------------------------------
    def tick(self, now_s: float) -> Tick | None:
        """One period at `now_s` [s, monotonic]: advance the active execution, send its setpoint and any status change."""
        with self._lock:
            return self._tick(now_s)

    def _tick(self, now_s: float) -> Tick | None:
        execution, state = self._active, self._state
        if execution is None:
            return None
        origin = self._goals.get(execution.goal_id, ({}, None))[1]
        tick = execution.tick(now_s, state)
        if tick.started:
            self.status.send(origin_stamp_s=origin, goal_id=execution.goal_id, state="executing",
                             reason=f"streaming {len(execution.trajectory.times_s)} setpoints at 100 Hz")
        if tick.setpoint is not None:
            sp = tick.setpoint
            self.command.send(origin_stamp_s=origin, robot="jaco2", names=JACO2_JOINTS, positions=tuple(sp.position.tolist()),
                              velocities=tuple(sp.velocity.tolist()))
        if tick.outcome is not None:
            out = tick.outcome
            self._active = None
            self.node.detail["active_goal"] = None
            self._finish(execution, out.state, out.reason, out.error_m, out.duration_s)
            log.info("goal %s %s: %s", execution.goal_id, out.state, out.reason)
        return tick

    def close(self) -> None:
        """Drop the planner now: the node's reference cycles would keep Ruckig's objects alive until
        interpreter exit, where nanobind reports them as leaks."""
        with self._lock:
            self._active = None
            watch, self._watch = self._watch, None
        if watch is not None:
            watch.undeclare()
        self.planner = None  # type: ignore[assignment]

    def run(self) -> None:
        """Tick every planner period on absolute deadlines until the node stops.

        Each tick is evaluated at its nominal deadline, so on schedule the k-th setpoint of a
        trajectory is exactly its k-th sample whatever the sleep jitter; a tick late by more than
        a period moves the schedule to now (samples are skipped, never sent in a burst).
        """
        period = self.planner.settings.dt_s
        deadline = time.monotonic()
        while not self.node.stopping:
            self.tick(deadline)
            deadline += period
            delay = deadline - time.monotonic()
            if delay > 0:
                self.node.wait(delay)
            elif delay < -period:
                deadline = time.monotonic()


def main(settings: Settings) -> None:
    with service_node(CONTRACT, settings) as node:
        service = TrajectoryPlanning(node, settings)
        node.subscribe("jaco2/state", service.on_state)
        node.subscribe("jaco2/waypoints", service.on_waypoints, on_reject=service.on_garbage)
        node.request("cancel", service.cancel)
        node.ready()
        service.run()
    service.close()  # after the node has stopped its input threads
