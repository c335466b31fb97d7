"""policy-inference on the bus: reach goals in; the policy's joint waypoints Φ (or a rejection) out.

Every goal on ``jaco2/goal`` is answered (FIFO, not latest-value: a goal is a request, not a
control input). The policy is rolled out in the service's own kinematic Jaco2 model
(`rollout.ReachPlanner`) from the pose it was trained from — seed 0's drooping start pose turned
by joint 1 into the goal's octant — not from the measured ``jaco2/state``: the actor only knows
the states its training episodes visited, so a rollout from an arbitrary arm pose would be
outside what was learned and evaluated. The waypoints therefore start with that start pose
(row 0); the trajectory planner first brings the arm there from wherever it is, then follows Φ.

A goal is rejected — ``jaco2/goal_status`` state "rejected" with the reason, a health count by
reason, and no waypoints — when it cannot be decoded (wrong schema, NaN, missing fields; answered
when its ``goal_id`` can still be read), lies outside the arm's workspace (beyond reach, inside
the base column, below the table: `rollout.Workspace`), the rollout ends in a collision, no
policy could be loaded at start (missing, unreadable, damaged, or of other sizes than the env's:
`Policy.load`, `Policy.check_env`), or planning raised (reason "internal", also the service's
last_error).

A rollout that ends with a human rule broken is finished by the rule planner (``--refine``, on by
default; `rollout.refine`): the waypoints then hold the policy's steps up to a hand-over waypoint
and the planner's after it, and ``policy_steps`` says which is which. ``--no-refine`` publishes the
policy's waypoints alone; the rule-blind ``--planner dls`` baseline is never refined.

``--planner dls`` swaps the actor for rollout.py's damped-least-squares baseline (same action
space and rollout, blind to the human rules, which the waypoints then report as broken): for
comparison, and to run the stack before a policy is trained.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import Counter

from services.policy_inference.contract import CONTRACT, Settings
from services.policy_inference.env import ReachEnv, WorkingRegion
from services.policy_inference.rollout import HUMAN_RULES, GoalRejected, ReachPlanner, RolloutResult, RolloutSettings, dls_policy
from shared import codec
from shared.bus import Node
from shared.errors import MimicError
from shared.messages import ReachGoal
from shared.robots.jaco2 import JACO2_JOINTS
from shared.service import service_node

log = logging.getLogger("mimic.policy-inference")


def rule_summary(result: RolloutResult) -> dict[str, bool]:
    """The rule checks a JointWaypoints carries, flat and named.

    ``<rule>_every_step``: held at every waypoint after the start; ``<rule>_kept``: held from some
    waypoint on through the end (the start pose cannot meet the α rule, see RolloutResult);
    ``<rule>_at_end``: held at the last waypoint; ``reached``: within 1 cm in the policy's model;
    ``all_hold``: reached with every rule at the end; ``humanlike``: reached, all rules at every step.
    """
    out: dict[str, bool] = {}
    kept = result.kept_once_held
    for rule in HUMAN_RULES:
        out[f"{rule}_every_step"] = result.held_every_step[rule]
        out[f"{rule}_kept"] = kept[rule]
        out[f"{rule}_at_end"] = result.held_at_end[rule]
    out["reached"] = result.held_at_end["reached"]
    out["all_hold"] = result.held_at_end["all_hold"]
    out["humanlike"] = result.humanlike
    return out



class PolicyInference:
    """Holds the policy and its kinematic model; plans each goal and publishes the answer."""

    def __init__(self, node: Node, settings: Settings) -> None:
        self.node, self.settings = node, settings
        self.waypoints = node.publisher("jaco2/waypoints")
        self.status = node.publisher("jaco2/goal_status")
        self.goal_key = node.keys.topic("jaco2/goal")
        self._reasons: Counter[str] = Counter()
        self._lock = threading.Lock()
        self.planner: ReachPlanner | None = None
        self.region: WorkingRegion | None = None  # where the policy was trained (None: the dls baseline, no region)
        self.load_error = ""
        # the rule-blind baseline is never refined, and a rollout that never stops leaves no steps to refine in
        refine = settings.refine and settings.planner == "policy" and settings.stop_on != "never"
        rollout = RolloutSettings(stop_on=settings.stop_on, refine=refine)
        if settings.planner == "dls":
            self.planner = ReachPlanner(dls_policy(ReachEnv(rollout.env)), rollout)  # its Jacobians on its own model
            node.detail["policy"] = "dls baseline (damped least squares, rule-blind)"
        else:
            try:
                from services.policy_inference.policy import Policy  # torch: only this host imports it

                policy = Policy.load(settings.policy)
                planner = ReachPlanner(policy, rollout)
                policy.check_env(planner.env, settings.policy / "policy.json")  # sizes, before any goal
                # the targets it learned (policies from before the record: the default region)
                recorded = policy.stats.get("region")
                self.region = WorkingRegion() if recorded is None else WorkingRegion.from_json(recorded)
                node.detail["policy_region"] = self.region.to_json()
                self.planner = planner
                node.detail["policy"] = str(settings.policy)
                node.detail["policy_command"] = policy.stats.get("command", "")
            except MimicError as exc:
                self.load_error = str(exc)
        node.detail["rejected_goals"] = {}

    def ready(self) -> None:
        """Listed on the bus either way: 'ok' with a policy; 'degraded' (the load error as last_error) without
        one, still answering every goal with a rejection that says why."""
        self.node.ready()
        if self.planner is None:
            self.node.error(f"no policy loaded, every goal will be rejected: {self.load_error}")

    def _rejected(self, goal_id: str | None, reason: str, detail: str, origin: float | None = None) -> None:
        with self._lock:
            self._reasons[reason] += 1
            self.node.detail["rejected_goals"] = dict(self._reasons)
        if goal_id is not None:
            self.status.send(origin_stamp_s=origin, goal_id=goal_id, state="rejected", reason=f"{reason}: {detail}")

    def on_garbage(self, payload: bytes, reason: str) -> None:
        """A goal payload the codec refused (already counted by the node): answer it if it has an id."""
        self._rejected(codec.peek_str(payload, "goal_id"), "malformed", reason)

    def on_goal(self, goal: ReachGoal) -> None:
        origin = goal.header.origin_stamp_s
        if self.planner is None:
            self.node.reject(self.goal_key, f"goal {goal.goal_id}: no policy loaded")
            self._rejected(goal.goal_id, "no_policy", f"policy-inference has no policy ({self.load_error})", origin)
            return
        started = time.perf_counter()
        try:
            result = self.planner.plan(goal.position_base)
        except GoalRejected as exc:
            self.node.reject(self.goal_key, f"goal {goal.goal_id}: {exc.reason}: {exc.detail}")
            self._rejected(goal.goal_id, exc.reason, exc.detail, origin)
            return
        except Exception as exc:  # noqa: BLE001 - a planner fault must still answer the goal, or its sender waits to its timeout
            log.exception("goal %s: planning failed", goal.goal_id)
            detail = f"planning failed ({type(exc).__name__}: {exc})"
            self.node.error(f"goal {goal.goal_id}: {detail}")
            self._rejected(goal.goal_id, "internal", detail, origin)
            return
        plan_ms = 1e3 * (time.perf_counter() - started)
        if result.collision:
            detail = (f"the policy's rollout collides at step {result.steps} "
                      f"({result.final_error_m:.3f} m from the goal); no waypoints sent")
            self.node.reject(self.goal_key, f"goal {goal.goal_id}: collision: {detail}")
            self._rejected(goal.goal_id, "collision", detail, origin)
            return
        self.waypoints.send(
            origin_stamp_s=origin,
            goal_id=goal.goal_id,
            names=JACO2_JOINTS,
            waypoints=tuple(result.waypoints.ravel().tolist()),
            goal_base=tuple(result.goal.tolist()),
            predicted_error_m=result.final_error_m,
            tolerance_m=goal.tolerance_m,
            rules=rule_summary(result),
            policy_steps=result.policy_steps,
            notes=self._notes(result.goal),
        )
        log.info("goal %s: %d steps (%d refined), predicted error %.4f m, all rules at end %s (%.1f ms)", goal.goal_id,
                 result.steps, result.refined_steps, result.final_error_m, result.held_at_end["all_hold"], plan_ms)


    def _notes(self, goal) -> tuple[str, ...]:
        """What the user should know of a plan: a goal outside the region the policy learned is
        planned anyway (the rule planner may still finish it), but expect a larger error."""
        region = self.region
        if region is None or region.contains(goal):
            return ()
        return (f"the goal is outside the region the policy was trained on (radius {region.radius_m[0]:.2f}–"
                f"{region.radius_m[1]:.2f} m from the shoulder, elevation {region.elevation_rad[0]:+.2f} to "
                f"{region.elevation_rad[1]:+.2f} rad, above {region.min_height_m:.2f} m): expect a larger error",)


def main(settings: Settings) -> None:
    with service_node(CONTRACT, settings) as node:
        service = PolicyInference(node, settings)
        node.subscribe("jaco2/goal", service.on_goal, on_reject=service.on_garbage)
        service.ready()
        node.wait()

