"""Benchmark the simulation core: real-time factor per robot at its physics rate, and snapshot rate.

For each robot, on one core (the process pins itself to one CPU where the OS allows), medians of
``--repeats`` runs of ``--seconds`` simulated seconds:

* ``raw``: a bare ``mj_step`` loop on the same scene — the baseline, no gate, no snapshots;
* ``gated``: ``Simulator.step`` in 10 ms slices with a command every slice (safety gate per step);
* ``service``: what one 100 Hz publish period costs the service core — command, step 10 ms,
  snapshot — as a real-time factor and as the period rate it could sustain;
* ``snapshot``: ``Simulator.snapshot()`` alone, per second.

Then, through the bus (``--bus-seconds``, 0 to skip): the simulation service itself as a process
(pinned to the same one CPU) behind a router (its own process, not pinned), states counted by a
subscriber in this process (not pinned) — in realtime pacing (the rate it holds: 100 Hz nominal, with inter-arrival p50/p99)
and in fast pacing (the most states per second it gets onto the bus, and the real-time factor of
its simulation clock as seen by the subscriber); sequence gaps count states lost on the way.

Usage: ``.venv/bin/python scripts/bench_simulation.py [--seconds 10] [--repeats 5] [--bus-seconds 5]``.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import zenoh

from services.simulation.physics import Simulator
from shared import codec
from shared.bus import zenoh_config
from shared.messages import RobotState
from shared.lifeline import child_env
from shared.router import wait_for_endpoint
from benchutil import pin_to_one_core  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

PERIOD_S = 0.01
GOAL_NAO_RTF = 5.0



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


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def bus_rate(robot: str, pacing: str, seconds: float, cpu: int | None) -> dict[str, float]:
    """Run the service (pinned to ``cpu``) behind a router; count the states this process receives."""
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    router = subprocess.Popen([sys.executable, "-m", "shared.router", "--listen", endpoint], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=child_env())
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    service = None
    try:
        wait_for_endpoint(endpoint, 15)
        received: list[tuple[float, bytes]] = []
        with zenoh.open(zenoh_config(endpoint)) as session:
            sub = session.declare_subscriber(f"mimic/{robot}/state", lambda s: received.append((time.perf_counter(), s.payload.to_bytes())))
            service = subprocess.Popen(
                [sys.executable, "-m", "services.simulation", "--router", endpoint, "--robot", robot, "--pacing", pacing,
                 "--log-level", "warning"], cwd=ROOT, preexec_fn=pin, env=child_env())
            deadline = time.monotonic() + 60
            while not received and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(1.0)  # warm-up
            first = len(received)
            time.sleep(seconds)
            last = len(received)
            sub.undeclare()
        window = received[first:last]
        if len(window) < 2:
            return {"rate": 0.0, "rtf": 0.0, "lost": float("nan"), "p50_ms": float("nan"), "p99_ms": float("nan")}
        a, b = codec.decode(window[0][1], RobotState), codec.decode(window[-1][1], RobotState)
        wall = window[-1][0] - window[0][0]
        gaps = np.diff([t for t, _ in window]) * 1e3
        return {
            "rate": (len(window) - 1) / wall,
            "rtf": (b.sim_time_s - a.sim_time_s) / wall,
            "lost": (b.header.seq - a.header.seq + 1) - len(window),
            "p50_ms": float(np.percentile(gaps, 50)),
            "p99_ms": float(np.percentile(gaps, 99)),
        }
    finally:
        for proc in (service, router):
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=5, help="runs per measurement (medians printed)")
    parser.add_argument("--robots", nargs="+", default=["nao", "jaco2"], choices=["nao", "jaco2"])
    parser.add_argument("--bus-seconds", type=float, default=5.0, help="seconds of states counted per bus run (0: skip)")
    args = parser.parse_args()
    allowed = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    cpu = min(allowed) if allowed else None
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
    if args.bus_seconds <= 0:
        return
    if allowed is not None:
        os.sched_setaffinity(0, allowed)  # only the service is pinned; the router and subscriber may use the rest
    print(f"through the bus: the service process pinned to CPU {cpu}, router and subscriber on CPUs {sorted(allowed or [])}; "
          f"{args.bus_seconds:g} s counted after 1 s warm-up")
    print(f"{'robot':6} {'pacing':9} {'states/s':>9} {'sim RTF':>8} {'lost':>6} {'gap p50':>8} {'gap p99':>8}")
    for robot in args.robots:
        for pacing in ("realtime", "fast"):
            r = bus_rate(robot, pacing, args.bus_seconds, cpu)
            print(f"{robot:6} {pacing:9} {r['rate']:>9.1f} {r['rtf']:>8.2f} {r['lost']:>6.0f} {r['p50_ms']:>6.2f}ms {r['p99_ms']:>6.2f}ms")


if __name__ == "__main__":
    main()
