"""Benchmark the balance QP: solve time p50/p99 per back end on one realistic sequence, and the whole control period.

The sequence is what the BalanceController builds, period by period (10 ms), for a scripted
session: double support with arm and torso waves, a left one-leg stand with the free leg and arms
moving, back to double support, a 0.1 m walk forward and a 0.3 rad turn. The controller is run
kinematically (no physics): its QP model is open-loop in the measured state (that only feeds the
measured-margin diagnostic), so these are the same problems it solves in the simulator.

Every back end then solves the recorded problems in order, in the same process, each with its
own state:

* ``osqp reduced warm`` (the controller's default): equality-eliminated problem, persistent OSQP
  solver per problem shape, updated in place and warm-started from the last solution;
* ``osqp reduced cold``: the same without the warm start;
* ``qpsolvers osqp``: ``qpsolvers.solve_problem`` with OSQP on the full problem (OSQP set up on
  every call, qpsolvers' initvals warm start);
* ``qpsolvers daqp``: qpsolvers' dense active-set solver on the full problem.

Reported: solve time p50/p99/max [ms] (the QP call alone, as WholeBodyQp.solve times it, the
equality elimination included), failures, ratios to the default, OSQP iterations (a noise-free
measure of the work), and the largest deviation of each back end's solution from the default's
(max |dv| [m/s, rad/s]: equal problems, so only the tolerance and the QP's flat directions show). Then the whole control period (BalanceController.step:
kinematics, Jacobians, assembly, solve, integration) p50/p99 [ms]. Goal: QP p99 <= 2 ms.

Usage: ``.venv/bin/python scripts/bench_balance_qp.py [--repeats 3]``. Pinned to one core where
the OS allows; on the shared 2-core dev machine the numbers are noisy.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import NamedTuple

import numpy as np

from services.balance_control.controller import BalanceController, BalanceSettings
from services.balance_control.footsteps import WalkCommand
from services.balance_control.qp import Problem, QpSettings, WholeBodyQp
from shared.errors import SolverError
from shared.robots.nao import stand_pose
from benchutil import pin_to_one_core  # noqa: E402

GOAL_P99_MS = 2.0
BACKENDS = {
    "osqp reduced warm": ("osqp", True),
    "osqp reduced cold": ("osqp", False),
    "qpsolvers osqp": ("qpsolvers-osqp", True),
    "qpsolvers daqp": ("daqp", True),
}



def targets_at(t: float) -> dict[str, float]:
    """Arm, head and torso waves around the stand pose [rad] (hip pitch bends the torso)."""
    st = stand_pose()
    w = 2 * math.pi * 0.4 * t
    return {
        **st,
        "HeadYaw": 0.5 * math.sin(w),
        "LShoulderPitch": st["LShoulderPitch"] - 0.8 * (1 - math.cos(w)),
        "RShoulderPitch": st["RShoulderPitch"] - 0.6 * (1 - math.cos(1.3 * w)),
        "LShoulderRoll": st["LShoulderRoll"] + 0.4 * (1 - math.cos(w)),
        "RElbowRoll": st["RElbowRoll"] + 0.5 * math.sin(w),
        "LHipPitch": st["LHipPitch"] - 0.25 * (1 - math.cos(0.5 * w)),
        "RHipPitch": st["RHipPitch"] - 0.25 * (1 - math.cos(0.5 * w)),
    }


def free_leg_wave(t: float) -> dict[str, float]:
    st = stand_pose()
    w = 2 * math.pi * 0.3 * t
    return {"RHipPitch": st["RHipPitch"] - 0.3 * (1 - math.cos(w)), "RKneePitch": st["RKneePitch"] + 0.3 * (1 - math.cos(w))}


def record_sequence() -> tuple[list[Problem], list[float], list[str], int]:
    """Run the scripted session; returns each period's Problem, step() time [s] and phase, and the
    number of periods whose soft (CoM-polygon) rows had to give."""
    ctrl = BalanceController(BalanceSettings())
    dt = ctrl.settings.dt_s
    problems, step_s, phases, relaxed = [], [], [], 0
    script = [  # (duration [s], mode, walk command at the first period, target function)
        (3.0, "double", None, targets_at),
        (6.0, "left", None, lambda t: {**targets_at(t), **free_leg_wave(t)}),
        (3.5, "double", None, targets_at),
        (6.0, "double", WalkCommand(0.1, 0.0, 0.0), lambda t: {}),
        (6.0, "double", WalkCommand(0.0, 0.0, 0.3), lambda t: {}),
    ]
    t = 0.0
    for duration, mode, walk, fn in script:
        for k in range(int(round(duration / dt))):
            t0 = time.perf_counter()
            out = ctrl.step(fn(t), mode, walk if k == 0 else None)
            step_s.append(time.perf_counter() - t0)
            if out.diagnostics.held:
                raise SolverError(f"the scripted session failed at t = {t:.2f} s: {out.diagnostics.error}")
            problems.append(ctrl.last_problem)
            phases.append(out.diagnostics.phase)
            relaxed += "soft rows relaxed" in out.diagnostics.qp_status
            t += dt
    return problems, step_s, phases, relaxed


class Run(NamedTuple):
    times_s: np.ndarray
    solutions: list[np.ndarray | None]
    failed: int
    iterations: np.ndarray  # OSQP iterations per solve (reduced back end only, else empty)


def solve_all(problems: list[Problem], solver: str, warm: bool) -> Run:
    """Solve the sequence in order with a fresh WholeBodyQp (fresh solver state)."""
    model = BalanceController().model
    qp = WholeBodyQp(model, QpSettings(solver=solver, warm_start=warm))
    times, sols, iters, failed = [], [], [], 0
    for p in problems:
        try:
            sol = qp.solve(p)
            times.append(sol.solve_time_s)
            sols.append(sol.v)
            if solver == "osqp":
                iters.append(qp._osqp.last_iterations)
        except SolverError:
            failed += 1
            sols.append(None)
    return Run(np.array(times), sols, failed, np.array(iters))


def ms(x: np.ndarray, q: float) -> float:
    return float(np.percentile(x, q) * 1e3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="solve the sequence this many times per back end")
    args = parser.parse_args()
    note = pin_to_one_core()
    problems, step_s, phases, relaxed = record_sequence()
    sizes = {p.A.shape[0]: 0 for p in problems}
    print(f"balance QP benchmark ({note}); {len(problems)} periods of 10 ms; {problems[0].P.shape[0]} variables, "
          f"equality rows {sorted(sizes)}, inequality rows {problems[0].G.shape[0]} hard + "
          f"{0 if problems[0].soft is None else problems[0].soft.G.shape[0]} soft (CoM polygon), "
          f"soft rows relaxed in {relaxed} periods")
    counts = {p: phases.count(p) for p in dict.fromkeys(phases)}
    print("phases:", ", ".join(f"{k} {v}" for k, v in counts.items()))
    reference = None
    print(f"{'back end':20s} {'p50 ms':>7s} {'p99 ms':>7s} {'max ms':>7s} {'fails':>5s} {'max |dv|':>9s} "
          f"{'p50/default':>11s} {'p99/default':>11s} {'iters p50/p99':>13s}")
    base = None
    for name, (solver, warm) in BACKENDS.items():
        runs = [solve_all(problems, solver, warm) for _ in range(args.repeats)]
        times = np.concatenate([r.times_s for r in runs])
        last = runs[-1]
        if reference is None:
            reference = last.solutions
        dev = max((float(np.max(np.abs(a - b))) for a, b in zip(last.solutions, reference)
                   if a is not None and b is not None), default=float("nan"))
        p50, p99 = ms(times, 50), ms(times, 99)
        base = (p50, p99) if base is None else base
        its = (f"{np.percentile(last.iterations, 50):.0f}/{np.percentile(last.iterations, 99):.0f}"
               if len(last.iterations) else "-")
        print(f"{name:20s} {p50:7.3f} {p99:7.3f} {times.max() * 1e3:7.3f} {last.failed:5d} {dev:9.2e} "
              f"{p50 / base[0]:11.2f} {p99 / base[1]:11.2f} {its:>13s}")
    st = np.array(step_s)
    print(f"whole control period (BalanceController.step, default back end, one pass): p50 {ms(st, 50):.3f} ms, "
          f"p99 {ms(st, 99):.3f} ms, max {st.max() * 1e3:.3f} ms (period 10 ms)")
    default = np.concatenate([solve_all(problems, "osqp", True).times_s for _ in range(args.repeats)])
    verdict = "meets" if ms(default, 99) <= GOAL_P99_MS else "misses"
    print(f"default back end QP p99 {ms(default, 99):.3f} ms {verdict} the {GOAL_P99_MS} ms goal")


if __name__ == "__main__":
    main()
