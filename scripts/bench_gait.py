"""Benchmark the walk planner: ZMP preview control of a walk's CoM, modal (lfilter) vs the per-period loop.

    .venv/bin/python scripts/bench_gait.py [--repeats 20]

A walk is planned whole when it starts (and re-planned when it is stopped), inside one 10 ms period
of balance-control's control loop, so its cost is a stall of that loop. In one process, on the same
inputs:
(a) the closed loop simulated in modal coordinates (`preview._simulate_modes`, what `preview_com` runs)
    against the per-period recursion (`preview._simulate_loop`, the fallback and the design before),
    for a 5 s and a 37 s reference (the DeepMimic clips' longest walk command: 0.99 m and 2.68 rad,
    51 steps);
(b) `preview_com` itself and a whole `Gait` (footstep plan, ZMP layout, preview) for 0.45 m, 1 m
    and the 1 m + 2.68 rad walk;
(c) the control periods around a walk's start: `BalanceController.step` with the NAO in MuJoCo in
    lockstep (outside the timing), a walk queued after 0.5 s of standing, the longest of the
    periods from its arrival to 10 periods after it starts, planned in stages
    (`walk_plan_in_stages`, the default) and whole in the period it starts in, interleaved.
Prints medians and p99 [ms] and the ratios loop / modal.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.balance_control import preview as P  # noqa: E402
from services.balance_control.footsteps import Footstep, WalkCommand  # noqa: E402
from services.balance_control.gait import Gait  # noqa: E402


def timed(fn, repeats: int) -> tuple[float, float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(out)), float(np.percentile(out, 99))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    settings = P.PreviewSettings(dt_s=0.01, com_height_m=0.26)
    loop = P.closed_loop(settings)
    if loop.poles is None:
        print("the closed loop has no usable modes with these settings: preview_com runs the per-period loop")
        return 1
    rng = np.random.default_rng(0)
    s0 = np.array([[0.0, 0.0], [0.01, -0.02], [0.05, 0.0], [0.1, -0.1]])
    print(f"closed-loop simulation, median / p99 of {args.repeats} [ms]:")
    for periods in (500, 3700):
        ref = np.cumsum(rng.normal(0.0, 0.003, (periods, 2)), axis=0)
        ff = rng.normal(0.0, 0.01, (periods, 2))
        modal = timed(lambda: P._simulate_modes(loop, s0, ref, ff), args.repeats)
        direct = timed(lambda: P._simulate_loop(loop, s0, ref, ff), args.repeats)
        diff = np.abs(P._simulate_modes(loop, s0, ref, ff) - P._simulate_loop(loop, s0, ref, ff)).max()
        print(f"  {periods:5d} periods: modal {modal[0]:7.2f} / {modal[1]:7.2f}   per-period loop {direct[0]:7.2f} / "
              f"{direct[1]:7.2f}   loop / modal {direct[0] / modal[0]:5.1f}x   max difference {diff:.1e} m")
    left, right = Footstep("left", 0.0, 0.05, 0.0), Footstep("right", 0.0, -0.05, 0.0)
    com = np.array([0.0, 0.0, 0.31])
    offsets = {"left": np.array([0.02, 0.0]), "right": np.array([0.02, 0.0])}
    print("whole walk plans (Gait: footsteps, ZMP layout, preview), median / p99 [ms]:")
    for label, command in (("0.45 m forward", WalkCommand(0.45, 0.0, 0.0)), ("1 m forward", WalkCommand(1.0, 0.0, 0.0)),
                           ("0.99 m, 2.68 rad", WalkCommand(0.99, 0.0, 2.68))):
        gait = Gait(left, right, command, com, 0.0, offsets, 0.01)
        ms = timed(lambda: Gait(left, right, command, com, 0.0, offsets, 0.01), args.repeats)
        print(f"  {label:<17} {len(gait.steps):3d} steps, {gait.length * 0.01:5.1f} s: {ms[0]:7.2f} / {ms[1]:7.2f}")
    print(f"the longest control period around a walk's start, median / max of {max(3, args.repeats // 4)} walks [ms]:")
    for label, command in (("0.45 m, 0.2 m, 0.5 rad", WalkCommand(0.45, 0.2, 0.5)), ("0.99 m, 2.68 rad", WalkCommand(0.99, 0.0, 2.68))):
        worst: dict[bool, list[float]] = {True: [], False: []}
        for _ in range(max(3, args.repeats // 4)):
            for staged in (True, False):
                worst[staged].append(_walk_start_ms(command, staged))
        line = "   ".join(f"{'staged' if k else 'whole'} {np.median(v):6.2f} / {max(v):6.2f}" for k, v in worst.items())
        print(f"  {label:<22} {line}   whole / staged (median) {np.median(worst[False]) / np.median(worst[True]):4.2f}x")
    return 0


def _walk_start_ms(command: WalkCommand, staged: bool) -> float:
    """The longest BalanceController.step [ms] from the period a walk is queued in to 10 periods after it starts."""
    from services.balance_control.controller import BalanceController, BalanceSettings, MeasuredState
    from services.simulation.physics import Simulator

    sim, ctrl = Simulator("nao"), BalanceController(BalanceSettings(walk_plan_in_stages=staged))
    times, started = [], None
    for k in range(120):
        snap = sim.snapshot()
        measured = MeasuredState(dict(zip(snap.names, snap.positions)), snap.base_position, snap.base_quaternion)
        t0 = time.perf_counter()
        out = ctrl.step(None, "double", command if k == 50 else None, measured)
        times.append((time.perf_counter() - t0) * 1e3)
        if started is None and out.diagnostics.phase == "walk":
            started = k
        sim.command(out.names, out.positions, out.velocities)
        sim.step(0.01)
        if started is not None and k >= started + 10:
            break
    if started is None:
        raise RuntimeError(f"the walk {command} did not start")
    return max(times[50:])


if __name__ == "__main__":
    raise SystemExit(main())
