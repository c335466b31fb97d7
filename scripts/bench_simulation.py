"""Benchmark the simulation core: real-time factor per robot at its physics rate, and snapshot rate.

For each robot, on one core (the process pins itself to one CPU where the OS allows), medians of
``--repeats`` runs of ``--seconds`` simulated seconds:

* ``raw``: a bare ``mj_step`` loop on the same scene — the baseline, no gate, no snapshots;
* ``gated``: ``Simulator.step`` in 10 ms slices with a command every slice (safety gate per step);
* ``service``: what one 100 Hz publish period costs the service core — command, step 10 ms,
  snapshot — as a real-time factor and as the period rate it could sustain;
* ``snapshot``: ``Simulator.snapshot()`` alone, per second.

Usage: ``.venv/bin/python scripts/bench_simulation.py [--seconds 10] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import mujoco
import numpy as np

from services.simulation.physics import Simulator

PERIOD_S = 0.01
GOAL_NAO_RTF = 5.0


def pin_to_one_core() -> str:
    """Pin this process to one CPU (the first allowed); returns a note for the report."""
    if not hasattr(os, "sched_setaffinity"):
        return "not pinned (no sched_setaffinity)"
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return f"pinned to CPU {cpu}"


def command_for(sim: Simulator, t: float) -> np.ndarray:
    """A gentle wave around the start pose, so the gate and servos have work to do."""
    wave = 0.05 * np.sin(2 * np.pi * 0.5 * t)
    q = sim.spec.home.copy()
    if sim.spec.name == "nao":  # arms and head only: the legs keep the robot standing
        arms = [i for i, j in enumerate(sim.spec.commanded) if j.startswith(("Head", "LShoulder", "RShoulder", "LElbow", "RElbow"))]
        q[arms] += wave
    else:
        q += wave
    return q


def raw_rtf(sim: Simulator, seconds: float) -> float:
    model, data = sim.model, mujoco.MjData(sim.model)
    if sim.spec.keyframe is not None:
        mujoco.mj_resetDataKeyframe(model, data, model.key(sim.spec.keyframe).id)
    else:
        data.qpos[: len(sim.spec.home)] = sim.spec.home
    n = int(round(seconds / model.opt.timestep))
    start = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return seconds / (time.perf_counter() - start)


def gated_rtf(sim: Simulator, seconds: float, snapshots: bool) -> float:
    sim.reset()
    periods = int(round(seconds / PERIOD_S))
    names = sim.spec.commanded
    start = time.perf_counter()
    for i in range(periods):
        sim.command(names, command_for(sim, i * PERIOD_S))
        sim.step(PERIOD_S)
        if snapshots:
            sim.snapshot()
    return seconds / (time.perf_counter() - start)


def snapshot_rate(sim: Simulator, count: int = 2000) -> float:
    start = time.perf_counter()
    for _ in range(count):
        sim.snapshot()
    return count / (time.perf_counter() - start)


def bench(robot: str, seconds: float, repeats: int) -> dict[str, float]:
    sim = Simulator(robot)
    gated_rtf(sim, 0.2, True)  # warm up
    rows = {"raw": [], "gated": [], "service": [], "snapshot": []}
    for _ in range(repeats):
        rows["raw"].append(raw_rtf(sim, seconds))
        rows["gated"].append(gated_rtf(sim, seconds, snapshots=False))
        rows["service"].append(gated_rtf(sim, seconds, snapshots=True))
        rows["snapshot"].append(snapshot_rate(sim))
    result = {k: statistics.median(v) for k, v in rows.items()}
    result["physics_hz"] = 1.0 / sim.timestep_s
    sim.reset()
    start = sim.snapshot()
    sim.step(seconds)
    result["fell"] = float(sim.snapshot().fallen and not start.fallen)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs per measurement (medians printed)")
    parser.add_argument("--robots", nargs="+", default=["nao", "jaco2"], choices=["nao", "jaco2"])
    args = parser.parse_args()
    note = pin_to_one_core()
    print(f"simulation benchmark: {args.seconds:g} s simulated x {args.repeats} runs, medians; {note}; mujoco {mujoco.__version__}")
    print(f"{'robot':6} {'physics':>8} {'raw RTF':>8} {'gated RTF':>10} {'service RTF':>12} {'periods/s':>10} "
          f"{'snapshots/s':>12} {'gated/raw':>10}")
    for robot in args.robots:
        r = bench(robot, args.seconds, args.repeats)
        print(f"{robot:6} {r['physics_hz']:>6.0f}Hz {r['raw']:>8.1f} {r['gated']:>10.1f} {r['service']:>12.1f} "
              f"{r['service'] / PERIOD_S:>10.0f} {r['snapshot']:>12.0f} {r['gated'] / r['raw']:>10.2f}")
        if robot == "nao":
            verdict = "meets" if r["service"] >= GOAL_NAO_RTF else "MISSES"
            print(f"       NAO service loop at 500 Hz physics + 100 Hz snapshots: {r['service']:.1f}x real time "
                  f"({verdict} the {GOAL_NAO_RTF:g}x goal); a 100 Hz publisher needs 100 periods/s, "
                  f"headroom {r['service'] / PERIOD_S / 100:.0f}x")


if __name__ == "__main__":
    main()
