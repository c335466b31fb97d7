"""Benchmark Jaco2 trajectory timing: ms per 20-waypoint trajectory (median, p99) vs TOPP-RA and one Ruckig solve.

Goal (issue 6): ≤ 1 ms per 20-waypoint trajectory at the 99th percentile. Measured in one process
on the same seeded waypoint sets (random walks of ≤ 0.15 rad per step per joint, like the reach
policy's, every third starting in motion):
(a) `TrajectoryPlanner.plan` — validation, the spline with the interior sections kept within the limits,
    Ruckig for the first and last section, 100 Hz sampling (the default, sections="spline");
(a') the same with every section a Ruckig problem (sections="ruckig": the design before, and the
    planner's fallback), interleaved case by case with (a) so both see the same machine;
(b) TOPP-RA (toppra 0.6, the alternative the issue names) on the same waypoints: a cubic spline path,
    joint velocity + acceleration constraints, parametrize and sample at 100 Hz;
(c) one Ruckig state-to-state solve of 6 joints (ANCHORS.md: ≈ 20 µs for 7 joints) for scale.
The machine is shared, so wall times are noisy; CPU (thread) time is printed beside them. The
bench runs at trajectory-planning's SCHED_FIFO priority (``--realtime-priority``, the service's
default; 0 for the normal scheduler), as the service plans (shared/realtime.py).
Run: .venv/bin/python scripts/bench_planning.py [--cases 300] [--repeats 1] [--toppra-cases 40]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import ruckig

from services.trajectory_planning.contract import Settings as PlanningServiceSettings
from services.trajectory_planning.limits import jaco2_limits
from services.trajectory_planning.planner import PlannerSettings, TrajectoryPlanner
from shared.realtime import set_realtime

CONTINUOUS = np.array([True, False, False, True, True, True])


def waypoint_case(seed: int, limits, n: int = 20, max_step: float = 0.15) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(waypoints n×6 wrapped to [0, 2π) on continuous joints, start position, start velocity) for one seed."""
    rng = np.random.default_rng(seed)
    lower = np.where(CONTINUOUS, -3.0, limits.position_lower + 0.05)
    upper = np.where(CONTINUOUS, 3.0, limits.position_upper - 0.05)
    q0 = rng.uniform(np.where(CONTINUOUS, -2.0, lower + 0.5), np.where(CONTINUOUS, 2.0, upper - 0.5))
    steps = np.clip(rng.uniform(-1, 1, 6) + rng.normal(0.0, 0.6, (n, 6)), -1.0, 1.0) * max_step
    walk = np.clip(q0 + np.cumsum(steps, axis=0), lower, upper)
    v0 = np.zeros(6) if seed % 3 else rng.uniform(-0.5, 0.5, 6) * limits.velocity
    return np.where(CONTINUOUS, np.mod(walk, 2 * np.pi), walk), q0, v0


def timed(fn, *args) -> tuple[float, float, object]:
    w0, c0 = time.perf_counter(), time.thread_time()
    out = fn(*args)
    return (time.perf_counter() - w0) * 1e3, (time.thread_time() - c0) * 1e3, out


def toppra_plan(waypoints: np.ndarray, q0: np.ndarray, limits) -> np.ndarray:
    """TOPP-RA through the same (unwrapped) points, velocity and acceleration limited, sampled at 100 Hz."""
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint

    points = np.vstack([q0, waypoints])
    path = ta.SplineInterpolator(np.linspace(0, 1, len(points)), points)
    vlim = np.stack([-limits.velocity, limits.velocity], axis=1)
    alim = np.stack([-limits.acceleration, limits.acceleration], axis=1)
    instance = algo.TOPPRA([constraint.JointVelocityConstraint(vlim), constraint.JointAccelerationConstraint(alim)],
                           path, parametrizer="ParametrizeConstAccel")
    trajectory = instance.compute_trajectory()
    t = np.arange(0.0, trajectory.duration, 0.01)
    return np.hstack([trajectory(t), trajectory(t, 1)])


def unwrap(waypoints: np.ndarray, q0: np.ndarray) -> np.ndarray:
    previous = np.vstack([q0, waypoints[:-1]])
    step = np.mod(waypoints - previous + np.pi, 2 * np.pi) - np.pi
    return np.where(CONTINUOUS, q0 + np.cumsum(step, axis=0), waypoints)


def stats(values: list[float]) -> str:
    a = np.asarray(values)
    return f"median {np.median(a):7.3f}  p99 {np.percentile(a, 99):7.3f}  max {a.max():7.3f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=300, help="waypoint sets for the planner and Ruckig (default 300)")
    parser.add_argument("--toppra-cases", type=int, default=40, help="of those, how many TOPP-RA times (default 40)")
    parser.add_argument("--repeats", type=int, default=1, help="plan every set this many times (default 1)")
    default_priority = PlanningServiceSettings.model_fields["realtime_priority"].default
    parser.add_argument("--realtime-priority", type=int, default=default_priority,
                        help=f"SCHED_FIFO priority to plan at, 0: the normal scheduler (default {default_priority}, the service's)")
    args = parser.parse_args(argv)
    scheduling = set_realtime(args.realtime_priority, "bench_planning")
    limits = jaco2_limits()
    planners = {"spline": TrajectoryPlanner(limits), "ruckig": TrajectoryPlanner(limits, PlannerSettings(sections="ruckig"))}
    cases = [waypoint_case(seed, limits) for seed in range(args.cases)]
    for planner in planners.values():
        for w, q0, v0 in cases[:10]:  # warm-up (imports, allocations)
            planner.plan(w, q0, v0)
        planner.plans = planner.fallbacks = 0
    wall = {k: [] for k in planners}
    cpu = {k: [] for k in planners}
    durations = {k: [] for k in planners}
    for _ in range(args.repeats):
        for w, q0, v0 in cases:
            for key, planner in planners.items():
                w_ms, c_ms, tr = timed(planner.plan, w, q0, v0)
                wall[key].append(w_ms)
                cpu[key].append(c_ms)
                durations[key].append(tr.duration_s)
    ours_wall = wall["spline"]
    top_wall, top_cpu = [], []
    for w, q0, _ in cases[: args.toppra_cases]:
        w_ms, c_ms, _ = timed(toppra_plan, unwrap(w, q0), q0, limits)
        top_wall.append(w_ms)
        top_cpu.append(c_ms)
    otg, inp, out = ruckig.Ruckig(6, 0.01), ruckig.InputParameter(6), ruckig.Trajectory(6)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = limits.velocity.tolist(), limits.acceleration.tolist(), limits.jerk.tolist()
    one_wall = []
    for w, q0, _ in cases:
        inp.current_position, inp.target_position = q0.tolist(), unwrap(w, q0)[-1].tolist()
        w_ms, _, _ = timed(otg.calculate, inp, out)
        one_wall.append(w_ms)
    spline, full = planners["spline"], planners["ruckig"]
    print(f"scheduling {scheduling['policy']} {scheduling['priority']} (asked {args.realtime_priority})")
    print(f"{args.cases} seeded 20-waypoint sets × {args.repeats} (Jaco2 limits: 36/48 °/s, 1.4 rad/s², 7 rad/s³); "
          f"trajectory duration median {np.median(durations['spline']):.2f} s (Ruckig sections "
          f"{np.median(durations['ruckig']):.2f} s); {spline.fallbacks} of {spline.plans} plans fell back to Ruckig sections")
    print(f"ours (spline, Ruckig ends)   wall ms: {stats(wall['spline'])}   CPU ms: {stats(cpu['spline'])}")
    print(f"ours (Ruckig every section)  wall ms: {stats(wall['ruckig'])}   CPU ms: {stats(cpu['ruckig'])}")
    print(f"TOPP-RA ({args.toppra_cases} sets)            wall ms: {stats(top_wall)}   CPU ms: {stats(top_cpu)}")
    print(f"one Ruckig solve (6 joints)  wall ms: {stats(one_wall)}")
    p99 = float(np.percentile(ours_wall, 99))
    print(f"goal p99 ≤ 1 ms per 20-waypoint trajectory: {'met' if p99 <= 1.0 else 'NOT met'} ({p99:.3f} ms wall); "
          f"spline / Ruckig sections (median wall) = {np.median(ours_wall) / np.median(wall['ruckig']):.2f}×, "
          f"p99 {p99 / np.percentile(wall['ruckig'], 99):.2f}×; TOPP-RA / ours (median wall) = "
          f"{np.median(top_wall) / np.median(ours_wall):.1f}×; {full.fallbacks} Ruckig-section fallbacks (expected 0)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
