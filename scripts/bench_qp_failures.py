"""Stress the balance QP's failure path: fast replays with delivery jitter, QP relaxed vs held on failure.

    MUJOCO_GL=osmesa .venv/bin/python scripts/bench_qp_failures.py [--clips walk punch] [--seeds 0-9]
        [--speed 3.333] [--passes 9] [--jitter-ms 30] [--uncapped] [--json out.json]

The in-process chain of scripts/bench_imitation_inprocess.py (DeepMimic clip -> Kinect noise ->
MotionMapper -> BalanceController every 10 ms -> MuJoCo, lockstep), with the mapped stream sped up
``--speed`` times (what ``mimic replay --speed`` does; 10/3 turns a 30 Hz clip into 100 Hz) and
each emission delivered late by a uniform 0..``--jitter-ms`` (seeded; emissions overtaken by a
later one are superseded, as on the bus's latest-value input), so that mode changes land at
other periods than in a clean lockstep run. For each clip and noise seed it runs the controller
twice on the same stream: ``relax`` (BalanceSettings.relax_failed_qp, the default: a QP with no
solution is solved in its relaxed form, qp.relax) and ``hold`` (the seed's rule: hold the last
stable pose). Per run: periods whose QP as posed failed, of them solved relaxed (with the smallest
alpha, the share of the feet's correction made) and held, the longest held streak, and falls.
Prints one line per run and the totals per clip and rule. ``--uncapped``: the support feet's drift
correction not capped (BalanceSettings.foot_speed_max / foot_rate_max very large, as before the
caps), which is what made the walk runs' QPs fail (21 of 40 runs, seeds 0-39); with the caps none did.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from bench_imitation_inprocess import PERIOD_S, map_stream  # noqa: E402

from services.balance_control.controller import BalanceController, BalanceSettings, MeasuredState  # noqa: E402
from services.capture_replay.noise import NoiseSettings, apply_noise  # noqa: E402
from services.capture_replay.readers import read_recording  # noqa: E402
from services.simulation.physics import Simulator  # noqa: E402


def run(rows, arrivals: np.ndarray, relax: bool, settle_s: float = 1.0, tail_s: float = 1.0, uncapped: bool = False) -> dict:
    """The controller over the emissions `rows`, emission i handed over at `arrivals[i]` [s]."""
    caps = {"foot_speed_max": 1e3, "foot_rate_max": 1e3} if uncapped else {}
    sim, ctrl = Simulator("nao"), BalanceController(BalanceSettings(relax_failed_qp=relax, **caps))
    order = np.argsort(arrivals, kind="stable")
    n = int(round((float(arrivals.max()) + tail_s) / PERIOD_S))
    nxt, targets, mode, lean, walks = 0, None, "double", None, []
    failed = relaxed = held = streak = longest = 0
    alpha_min, fell = 1.0, None
    for k in range(n):
        t = k * PERIOD_S
        while nxt < len(order) and t + 1e-9 >= arrivals[order[nxt]]:
            _, _, targets, mode, _, w, lean = rows[order[nxt]]
            if w is not None:
                walks.extend(ctrl.walk_pieces(w))
            nxt += 1
        snap = sim.snapshot()
        measured = MeasuredState(dict(zip(snap.names, snap.positions)), snap.base_position, snap.base_quaternion)
        for piece in walks:
            ctrl.queue_walk(piece)
        walks = []
        out = ctrl.step(targets, mode, None, measured, torso_tilt=lean)
        d = out.diagnostics
        if d.error is not None:
            failed += 1
        if d.held:
            held += 1
            streak += 1
            longest = max(longest, streak)
        else:
            streak = 0
            if d.correction < 1.0:
                relaxed += 1
                alpha_min = min(alpha_min, d.correction)
        sim.command(out.names, out.positions, out.velocities)
        sim.step(PERIOD_S)
        if sim.snapshot().fallen:
            fell = round(t, 2)
            break
    return {"failed": failed, "relaxed": relaxed, "held": held, "longest_held": longest,
            "alpha_min": alpha_min if relaxed else None, "fell_at_s": fell}


def _seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = (int(x) for x in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(x) for x in text.split(",")]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", nargs="+", default=["walk", "punch"])
    parser.add_argument("--seeds", default="0-9", help="noise seeds: a range 0-9 or a list 1,4,7")
    parser.add_argument("--speed", type=float, default=10 / 3)
    parser.add_argument("--passes", type=int, default=9)
    parser.add_argument("--jitter-ms", type=float, default=30.0)
    parser.add_argument("--settle-s", type=float, default=1.0)
    parser.add_argument("--uncapped", action="store_true", help="the feet's drift correction not capped (as before the caps)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    noise = NoiseSettings(jitter_m=0.006, leap_rate=0.005)
    report: dict[str, list[dict]] = {}
    print(f"speed {args.speed:.3g}, {args.passes} passes, delivery jitter 0-{args.jitter_ms:g} ms"
          f"{', feet correction uncapped' if args.uncapped else ''}; per run: "
          "QP failed as posed / solved relaxed (smallest alpha) / held (longest streak) periods, fall")
    for clip in args.clips:
        seq = read_recording(f"deepmimic:{clip}")
        for seed in _seeds(args.seeds):
            rows = map_stream(apply_noise(seq, noise, seed=seed), args.passes)
            rows = [(r[0] / args.speed, *r[1:]) for r in rows]
            delay = np.random.default_rng(1000 + seed).uniform(0.0, args.jitter_ms * 1e-3, len(rows))
            arrivals = np.array([args.settle_s + r[0] for r in rows]) + delay
            for rule in ("relax", "hold"):
                r = {"clip": clip, "seed": seed, "rule": rule, **run(rows, arrivals, rule == "relax", args.settle_s, uncapped=args.uncapped)}
                report.setdefault(f"{clip}/{rule}", []).append(r)
                alpha = f" ({r['alpha_min']:.2f})" if r["alpha_min"] is not None else ""
                fall = f", fell at {r['fell_at_s']} s" if r["fell_at_s"] is not None else ""
                print(f"  {clip:<8} seed {seed:>3} {rule:<5}  failed {r['failed']:>4}  relaxed {r['relaxed']:>3}{alpha:<7} "
                      f"held {r['held']:>4} ({r['longest_held']}){fall}", flush=True)
    print("totals: runs with a failed QP / relaxed / held periods (runs with any held) / falls")
    for key, runs in report.items():
        print(f"  {key:<14} {sum(r['failed'] > 0 for r in runs):>3} of {len(runs)} runs failed; "
              f"relaxed {sum(r['relaxed'] for r in runs)}, held {sum(r['held'] for r in runs)} "
              f"({sum(r['held'] > 0 for r in runs)} runs), falls {sum(r['fell_at_s'] is not None for r in runs)}")
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
