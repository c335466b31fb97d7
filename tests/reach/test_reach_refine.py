"""Rule refinement of a reach rollout: the rule planner finishes a path the policy began."""

import numpy as np
import pytest

from services.policy_inference.demos import DemoSettings, RulePlanner
from services.policy_inference.env import ReachEnv, WorkingRegion
from services.policy_inference.rollout import END_RULES, ReachPlanner, RolloutSettings, dls_policy
from shared.errors import MimicError

BOUND = ReachEnv().settings.max_delta_rad


def _targets(n, seed=5):
    rng = np.random.default_rng(seed)
    region = WorkingRegion()
    return [region.sample(rng, int(k)) for k in rng.integers(1, 5, n)]


@pytest.fixture(scope="module")
def planners():
    """The rule-blind DLS controller as the 'policy', planned with and without refinement."""
    env = ReachEnv()
    plain = ReachPlanner(dls_policy(env), RolloutSettings(stop_on="reached"))
    refined = ReachPlanner(dls_policy(env), RolloutSettings(stop_on="reached", refine=True))
    return plain, refined


@pytest.fixture(scope="module")
def pairs(planners):
    plain, refined = planners
    return [(plain.plan(g), refined.plan(g)) for g in _targets(12)]


def test_refinement_turns_rule_breaking_reaches_into_ones_holding_every_rule(pairs):
    """DLS reaches but breaks β1′ and the α′ ranges; refined, the same targets end reached with every rule."""
    assert all(p.success for p, _ in pairs)
    assert sum(p.held_at_end["all_hold"] for p, _ in pairs) <= 2
    refined_ok = [r for _, r in pairs if r.success and r.held_at_end["all_hold"]]
    assert len(refined_ok) >= 10, [(r.final_error_m, r.held_at_end) for _, r in pairs]
    assert all(r.refined_steps > 0 for r in refined_ok)


def test_refined_path_keeps_the_policy_prefix_the_step_bound_and_the_episode_length(pairs):
    for plain, refined in pairs:
        k = refined.policy_steps
        assert 0 <= k <= plain.steps
        np.testing.assert_allclose(refined.waypoints[: k + 1], plain.waypoints[: k + 1], atol=1e-6)
        assert refined.steps <= ReachEnv().settings.max_steps
        assert np.max(np.abs(np.diff(refined.waypoints, axis=0))) <= BOUND + 1e-6


def test_the_omega_rule_counts_the_policy_part_of_the_path(pairs):
    """Ω2 < Ω3 is over the whole path, the policy's steps included (eq. 9)."""
    for _, r in pairs:
        if r.held_at_end["all_hold"]:
            d = np.abs(np.diff(r.waypoints, axis=0))
            assert d[:, 1].sum() < d[:, 2].sum()


def test_a_rollout_already_holding_every_rule_is_not_refined():
    """The rule planner's own demo as the policy: nothing left to refine."""
    demo = RulePlanner()
    goal = _targets(1, seed=9)[0]
    q_star = demo.solve(goal)
    assert q_star is not None
    policy = lambda obs: demo.demo_action(obs["observation"][3:9], q_star)  # noqa: E731
    plain = ReachPlanner(policy, RolloutSettings(stop_on="all_hold")).plan(goal)
    refined = ReachPlanner(policy, RolloutSettings(stop_on="all_hold", refine=True)).plan(goal)
    assert plain.held_at_end["all_hold"]
    assert refined.refined_steps == 0 and refined.steps == plain.steps
    np.testing.assert_array_equal(refined.waypoints, plain.waypoints)


def test_a_policy_that_never_moves_is_replaced_by_the_rule_planner_from_the_start():
    """A still policy runs out of steps; the last resort hand-over is the start pose."""
    goal = _targets(1, seed=11)[0]
    r = ReachPlanner(lambda obs: np.zeros(6), RolloutSettings(stop_on="reached", refine=True)).plan(goal)
    assert r.policy_steps == 0 and r.success and r.held_at_end["all_hold"]


def test_solve_from_respects_the_rotation_already_spent_on_the_shoulder():
    """With Ω2 far ahead of any Ω3 the remaining steps can add, no pose satisfies eq. 9."""
    planner = RulePlanner(settings=DemoSettings(speed=1.0))
    goal = _targets(1, seed=13)[0]
    q0 = planner.start_pose(goal)
    assert planner.solve_from(goal, q0, (0.0, 0.0), 19) is not None
    assert planner.solve_from(goal, q0, (10.0, 0.0), 19) is None
    q = planner.solve_from(goal, q0, (0.5, 0.0), 19)
    if q is not None:  # eq. 9 with the spent rotation: 0.5 + |Δq2| < |Δq3|
        assert 0.5 + abs(q[1] - q0[1]) < abs(q[2] - q0[2])


def test_refine_needs_a_stop_rule():
    with pytest.raises(MimicError, match="refine"):
        RolloutSettings(stop_on="never", refine=True)


def test_a_policy_that_never_holds_every_rule_is_handed_over_at_its_reach_not_replaced():
    """Stopped on all_hold, a policy breaking a rule runs its 20 steps out, leaving no step to finish in from its
    last waypoints; the hand-over at its first waypoint within reach keeps its path up to there."""
    env = ReachEnv()
    plain = ReachPlanner(dls_policy(env), RolloutSettings(stop_on="all_hold"))
    refined = ReachPlanner(dls_policy(env), RolloutSettings(stop_on="all_hold", refine=True))
    kept = unrefined = 0
    for goal in _targets(12):
        p, r = plain.plan(goal), refined.plan(goal)
        if p.held_at_end["all_hold"]:
            continue
        assert p.steps == env.settings.max_steps  # ran out: no stop rule met
        reached = p.rules[:, END_RULES.index("reached")]
        assert reached.any()  # DLS reaches; it breaks β1′ and the α′ ranges
        first_reached = int(np.argmax(reached))
        if r.policy_steps == p.steps:  # no hand-over works (no human-like pose in reach): the policy's path stands
            unrefined += 1
            continue
        assert r.success and r.held_at_end["all_hold"], (r.final_error_m, r.held_at_end)
        last = p.steps
        assert r.policy_steps in (0, last - 2, last - 4, first_reached), (r.policy_steps, first_reached)
        np.testing.assert_allclose(r.waypoints[: r.policy_steps + 1], p.waypoints[: r.policy_steps + 1], atol=1e-6)
        kept += r.policy_steps == first_reached not in (last - 2, last - 4)
    assert kept >= 4 and unrefined <= 2, (kept, unrefined)  # 5 and 1 measured; 0 handed over at the reach before
