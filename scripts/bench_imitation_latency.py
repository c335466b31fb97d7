"""Where the capture -> command milliseconds go: motion-mapping and balance-control profiled in one process.

    MUJOCO_GL=osmesa .venv/bin/python scripts/bench_imitation_latency.py [--clip punch] [--passes 3] [--seed 0]

No bus, no router: the two services' own classes (``MotionMapping``, ``BalanceControl``) run against
a recording node whose publishers build, validate and encode every message exactly as the bus's
``Publisher.send`` does (``Message.build`` + ``codec.encode``) but do not put it on the wire.

1. motion-mapping, per skeleton frame (the noised clip, Kinect noise 6 mm jitter, 0.5 % leaps):
   decode of the frame's payload, ``MotionMapper.step``, the rest of ``on_skeleton`` (message
   build + encode of targets/mode/walk), the whole handler; with Python's GC on and off.
2. balance-control, per control period (100 Hz, the mapped targets at 30 Hz, the robot simulated in
   MuJoCo in lockstep, outside the timings): ``BalanceController.step``, of it the QP solve, and the
   command's build + encode; the whole ``tick``; with Python's GC on and off.
3. the control loop's scheduling (``BalanceControl.run`` on its own thread, event-driven or not):
   targets handed in at 30 Hz and at 100 Hz by a feeder thread (wall clock), states at 100 Hz;
   time from ``on_targets`` to the command that answers them, split into waiting (until the loop
   starts the step) and stepping.

All times are wall clock on this machine; on a shared machine they are "under load".
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

os.environ.setdefault("MUJOCO_GL", "osmesa")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from services.balance_control.contract import CONTRACT as BALANCE, Settings as BalanceServiceSettings  # noqa: E402
from services.balance_control.service import BalanceControl  # noqa: E402
from services.capture_replay.noise import NoiseSettings, apply_noise  # noqa: E402
from services.capture_replay.readers import read_recording  # noqa: E402
from services.motion_mapping.contract import CONTRACT as MAPPING, Settings as MappingServiceSettings  # noqa: E402
from services.motion_mapping.service import MotionMapping  # noqa: E402
from services.simulation.physics import Simulator  # noqa: E402
from shared import codec  # noqa: E402
from shared.messages import JointTargets, RobotState, SkeletonFrame  # noqa: E402
from shared.skeleton import TrackingState  # noqa: E402


class _Pub:
    """Builds, validates and encodes like ``shared.bus.Publisher.send``; keeps the send times."""

    def __init__(self, model, sink: list) -> None:
        self.model, self.sink, self.seq = model, sink, 0

    def send(self, *, origin_stamp_s=None, **fields):
        message = self.model.build(seq=self.seq, source="bench", origin_stamp_s=origin_stamp_s, **fields)
        codec.encode(message)
        self.seq += 1
        self.sink.append((time.perf_counter(), message))
        return message


class _Node:
    """The parts of ``shared.bus.Node`` the two services use."""

    def __init__(self, contract) -> None:
        self.contract, self.sent, self.errors = contract, [], []
        self.stopping, self.status, self.detail = False, "ok", {}
        self.keys = SimpleNamespace(topic=lambda t: t)

    def publisher(self, topic: str) -> _Pub:
        return _Pub(self.contract.port(topic).model, self.sent)

    def reject(self, key, reason):
        self.errors.append(reason)

    def error(self, text):
        self.errors.append(text)


def _pct(values, q) -> float:
    return float(np.percentile(np.asarray(values), q)) if len(values) else float("nan")


def _row(label: str, ms) -> str:
    return f"  {label:<44} p50 {_pct(ms, 50):7.3f}  p99 {_pct(ms, 99):7.3f}  max {np.max(ms):7.3f} ms  (n={len(ms)})"


def _frames(clip: str, passes: int, seed: int) -> list[bytes]:
    seq = apply_noise(read_recording(f"deepmimic:{clip}"), NoiseSettings(jitter_m=0.006, leap_rate=0.005), seed=seed)
    names = {int(s): s.name.lower() for s in TrackingState}
    out = []
    for p in range(passes):
        for k in range(len(seq)):
            m = SkeletonFrame.build(origin_stamp_s=time.time(), body_id=1, frame_index=p * len(seq) + k,
                                    positions_camera=tuple(seq.positions[k].ravel().tolist()),
                                    tracking=tuple(names[int(s)] for s in seq.tracking[k]))
            out.append(codec.encode(m))
    return out


def mapping_costs(payloads: list[bytes], gc_on: bool) -> tuple[list[JointTargets], dict[str, list[float]]]:
    node = _Node(MAPPING)
    svc = MotionMapping(node, MappingServiceSettings())
    step = svc.mapper.step
    inner: list[float] = []

    def timed_step(*a, **k):
        t = time.perf_counter()
        out = step(*a, **k)
        inner.append(1e3 * (time.perf_counter() - t))
        return out

    svc.mapper.step = timed_step
    dec, total = [], []
    (gc.enable if gc_on else gc.disable)()
    try:
        for payload in payloads:
            t0 = time.perf_counter()
            frame = codec.decode(payload, SkeletonFrame)
            t1 = time.perf_counter()
            svc.on_skeleton(frame)
            t2 = time.perf_counter()
            dec.append(1e3 * (t1 - t0))
            total.append(1e3 * (t2 - t0))
    finally:
        gc.enable()
    targets = [m for _, m in node.sent if isinstance(m, JointTargets)]
    handler = [t - d for t, d in zip(total, dec)]
    return targets, {"decode": dec, "mapper.step": inner, "build+encode (targets, mode, walk)": [h - s for h, s in zip(handler, inner)],
                     "on_skeleton": handler, "decode + on_skeleton": total}


def _state_message(sim: Simulator) -> RobotState:
    s = sim.snapshot()
    return RobotState.build(robot="nao", sim_time_s=float(s.sim_time_s), names=tuple(s.names),
                            positions=tuple(s.positions.tolist()), velocities=tuple(np.zeros(len(s.names)).tolist()),
                            base={"position": tuple(s.base_position.tolist()), "quaternion": tuple(s.base_quaternion.tolist())})


def balance_costs(targets: list[JointTargets]) -> dict[str, list[float]]:
    node = _Node(BALANCE)
    svc = BalanceControl(node, BalanceServiceSettings())
    ctrl = svc.controller
    sim = Simulator("nao")
    step, inner, solve = ctrl.step, [], []

    def timed_step(*a, **k):
        t = time.perf_counter()
        out = step(*a, **k)
        inner.append(1e3 * (time.perf_counter() - t))
        solve.append(1e3 * out.diagnostics.solve_time_s)
        return out

    ctrl.step = timed_step
    ticks, k = [], 0
    n_periods = int(len(targets) / 30.0 * 100) + 100
    for p in range(n_periods):
        svc.on_state(_state_message(sim))
        if p >= 100 and (p - 100) * 30 // 100 > k - 1 and k < len(targets):  # 30 Hz targets after 1 s standing
            svc.on_targets(targets[k])
            k += 1
        n0 = len(node.sent)
        t0 = time.perf_counter()
        svc.tick()
        ticks.append(1e3 * (time.perf_counter() - t0))
        if len(node.sent) > n0:
            cmd = node.sent[-1][1]
            sim.command(list(cmd.names), list(cmd.positions), list(cmd.velocities) if cmd.velocities else None)
        sim.step(0.01)
    tick_rest = [t - s for t, s in zip(ticks[-len(inner):], inner)]
    return {"controller.step": inner, "  of it: QP solve": solve, "tick - controller.step (build+encode command)": tick_rest,
            "tick": ticks}


def loop_latency(targets: list[JointTargets], rate_hz: float, event_driven: bool, seconds: float) -> dict[str, list[float]]:
    node = _Node(BALANCE)
    svc = BalanceControl(node, BalanceServiceSettings(event_driven=event_driven))
    sim = Simulator("nao")
    state = _state_message(sim)
    handed: dict[float, float] = {}
    stepped: dict[float, float] = {}
    tick = svc.tick

    def timed_tick():
        with svc._lock:
            t = svc._targets
            new = svc._targets_new
        if new and t is not None:
            stepped.setdefault(t[1].header.origin_stamp_s, time.perf_counter())
        tick()

    svc.tick = timed_tick
    loop = threading.Thread(target=svc.run, daemon=True)
    loop.start()
    t_end = time.perf_counter() + seconds
    nxt, k, last_state = time.perf_counter() + 0.5, 0, 0.0
    while time.perf_counter() < t_end:
        now = time.perf_counter()
        if now - last_state >= 0.01:
            svc.on_state(state)
            last_state = now
        if now >= nxt:
            base = targets[k % len(targets)]
            origin = time.time()
            msg = JointTargets.build(origin_stamp_s=origin, frame_index=k, names=base.names, positions=base.positions,
                                     held_chains=(), mapper="ga-lvvj")
            handed[origin] = time.perf_counter()
            svc.on_targets(msg)
            k += 1
            nxt += 1.0 / rate_hz
        time.sleep(max(0.0, min(nxt, last_state + 0.01) - time.perf_counter()))  # until the next input is due
    node.stopping = True
    loop.join(timeout=2.0)
    first_send: dict[float, float] = {}
    for t, m in node.sent:
        first_send.setdefault(m.header.origin_stamp_s, t)
    wait, stepping, total = [], [], []
    for origin, t_in in handed.items():
        if origin in first_send and origin in stepped:
            wait.append(1e3 * (stepped[origin] - t_in))
            stepping.append(1e3 * (first_send[origin] - stepped[origin]))
            total.append(1e3 * (first_send[origin] - t_in))
    return {"wait for the loop": wait, "step + build + encode": stepping, "on_targets -> command": total}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clip", default="punch")
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--loop-s", type=float, default=6.0, help="seconds of each control-loop scheduling run")
    args = parser.parse_args()
    payloads = _frames(args.clip, args.passes, args.seed)
    targets = []
    for gc_on in (True, False):
        targets, costs = mapping_costs(payloads, gc_on)
        print(f"motion-mapping per frame ({args.clip}, {len(payloads)} frames, GC {'on' if gc_on else 'off'}):")
        for label, ms in costs.items():
            print(_row(label, ms))
    for gc_on in (True, False):
        (gc.enable if gc_on else gc.disable)()
        try:
            costs = balance_costs(targets)
        finally:
            gc.enable()
        print(f"balance-control per period (100 Hz, {len(targets)} targets at 30 Hz, MuJoCo in lockstep, GC {'on' if gc_on else 'off'}):")
        for label, ms in costs.items():
            print(_row(label, ms))
    for rate in (30.0, 100.0):
        for event_driven in (True, False):
            lat = loop_latency(targets, rate, event_driven, args.loop_s)
            print(f"control loop, targets at {rate:.0f} Hz, event_driven={event_driven}:")
            for label, ms in lat.items():
                print(_row(label, ms))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
