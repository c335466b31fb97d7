"""Micro-benchmark of the typed bus path per stage: Message.build, codec.encode, codec.decode.

For four messages as the services send them (SkeletonFrame of 25 joints from capture-replay,
JointTargets of 26 NAO joints from motion-mapping, JointCommand of 26 NAO joints from
balance-control, RobotState of the NAO with 12 link frames from the simulation), each stage is
timed next to baselines measured in the same process, so the ratios survive a noisy machine:

* ``build``        : ``Model.build(seq=, source=, origin_stamp_s=, **fields)`` (what Publisher.send does);
* ``validate``     : baseline, pydantic's ``Model.model_validate`` of the same fields with a header map
                     (one validation pass, nothing of mimic's around it);
* ``encode``       : ``codec.encode(message)``;
* ``encode_generic``: baseline, ``msgpack.packb(codec._pack_floats(message.model_dump()))``, the generic
                     walk the codec used before it had per-model plans (identical bytes);
* ``packb``        : baseline, ``msgpack.packb`` of the message's field map prepared beforehand (the floor);
* ``decode``       : ``codec.decode(payload, Model)`` (unpack, header check, validation);
* ``unpack+validate``: baseline, ``msgpack.unpackb`` with the float64 extension hook and
                     ``Model.model_validate`` of the result (what decode did before);
* ``unpackb``      : baseline, ``msgpack.unpackb`` of the payload alone.

Two regimes: ``hot`` (blocks of 50 calls back to back, caches warm, the blocks round-robin over
every message and stage) and ``cold`` (one call every 2 ms, round-robin over every message and
stage, as a service sees it at 500 Hz with other processes running in between). Prints median and
p99 [µs] per stage and the ratio of medians to the baseline. The script asserts that
``codec.encode`` writes the same bytes as the generic walk (the wire format) before it times anything.

Usage: .venv/bin/python scripts/bench_codec.py [--hot 3000] [--cold 300] [--period-ms 2] [--only SkeletonFrame]
"""

from __future__ import annotations

import argparse
import gc
import random
import struct
import sys
import time
from collections.abc import Callable
from pathlib import Path

import msgpack
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared import codec  # noqa: E402
from shared.messages import JointCommand, JointTargets, Message, RobotState, SkeletonFrame  # noqa: E402
from shared.robots.nao import NAO_JOINTS  # noqa: E402

HOT_BLOCK = 50  # back-to-back calls per stage before the next stage's turn in the hot regime
#: The NAO link frames the simulation reports (services/simulation/robot.py NAO_LINK_BODIES).
NAO_LINKS = ("torso", "Head", "LBicep", "LForeArm", "RBicep", "RForeArm", "LThigh", "LTibia", "RThigh", "RTibia", "LFoot", "RFoot")


def _pose(rng: np.random.Generator) -> dict:
    q = rng.normal(size=4)
    return {"position": tuple(rng.normal(0, 0.2, 3).tolist()), "quaternion": tuple((q / np.linalg.norm(q)).tolist())}


def message_fields(seed: int = 0) -> dict[str, tuple[type[Message], dict]]:
    """Field maps as the services pass them to Publisher.send (tuples made from numpy ``tolist()``)."""
    rng = np.random.default_rng(seed)
    return {
        "SkeletonFrame": (SkeletonFrame, dict(
            body_id=72057594037944738, frame_index=1234, positions_camera=tuple((rng.normal(0, 0.3, 75) + 2.0).tolist()),
            tracking=("tracked",) * 23 + ("inferred", "not_tracked"), hand_left="open", hand_left_confidence="high",
            hand_right="closed", hand_right_confidence="low")),
        "JointTargets": (JointTargets, dict(
            frame_index=1234, names=NAO_JOINTS, positions=tuple(rng.uniform(-1, 1, len(NAO_JOINTS)).tolist()),
            held_chains=("left_leg: a point is missing or not tracked",), mapper="ga-lvvj", torso_tilt=(0.01, -0.02))),
        "JointCommand": (JointCommand, dict(
            robot="nao", names=NAO_JOINTS, positions=tuple(rng.uniform(-1, 1, len(NAO_JOINTS)).tolist()))),
        "RobotState": (RobotState, dict(
            robot="nao", sim_time_s=12.34, names=NAO_JOINTS, positions=tuple(rng.uniform(-1, 1, len(NAO_JOINTS)).tolist()),
            velocities=tuple(rng.normal(0, 0.1, len(NAO_JOINTS)).tolist()), base=_pose(rng),
            com_world=tuple(rng.normal(0, 0.1, 3).tolist()), support_polygon_world=tuple(rng.normal(0, 0.1, 8).tolist()),
            contact_left=True, contact_right=True, links={name: _pose(rng) for name in NAO_LINKS}, fallen=False)),
    }


def _ext_hook(code: int, data: bytes):
    return struct.unpack(f"<{len(data) // 8}d", data) if code == codec.FLOAT64_EXT else msgpack.ExtType(code, data)


def stages(model: type[Message], fields: dict) -> dict[str, tuple[Callable[[], object], str | None]]:
    """stage -> (call, the baseline it is compared with)."""
    message = model.build(seq=7, source="bench/0", origin_stamp_s=1.7e9, **fields)
    payload = codec.encode(message)
    dumped = message.model_dump(mode="python")
    packed_dump = codec._pack_floats(dumped)
    header = dumped["header"]
    with_header = {"header": header, **fields}
    assert codec.decode(payload, model) == message
    assert msgpack.packb(codec._pack_floats(message.model_dump(mode="python")), use_bin_type=True) == payload, "wire format changed"
    return {
        "build": (lambda: model.build(seq=7, source="bench/0", origin_stamp_s=1.7e9, **fields), "validate"),
        "validate": (lambda: model.model_validate(with_header), None),
        "encode": (lambda: codec.encode(message), "packb"),
        "encode_generic": (lambda: msgpack.packb(codec._pack_floats(message.model_dump(mode="python")), use_bin_type=True), "packb"),
        "packb": (lambda: msgpack.packb(packed_dump, use_bin_type=True), None),
        "decode": (lambda: codec.decode(payload, model), "unpackb"),
        "unpack+validate": (lambda: model.model_validate(msgpack.unpackb(payload, raw=False, ext_hook=_ext_hook)), "unpackb"),
        "unpackb": (lambda: msgpack.unpackb(payload, raw=False, ext_hook=_ext_hook), None),
    }


def time_one(call: Callable[[], object]) -> float:
    t0 = time.perf_counter_ns()
    call()
    return (time.perf_counter_ns() - t0) * 1e-3


def run(hot: int, cold: int, period_s: float, only: list[str] | None) -> None:
    plans = {name: stages(model, fields) for name, (model, fields) in message_fields().items() if not only or name in only}
    hot_us: dict[tuple[str, str], list[float]] = {(name, stage): [] for name, plan in plans.items() for stage in plan}
    order = list(hot_us)
    rng = random.Random(1)
    for name, stage in order:
        for _ in range(200):
            plans[name][stage][0]()  # warm-up: pydantic's and msgpack's first calls
    for _ in range(max(1, hot // HOT_BLOCK)):
        rng.shuffle(order)  # blocks of back-to-back calls, round-robin: load from other jobs hits every stage alike
        for name, stage in order:
            call = plans[name][stage][0]
            hot_us[(name, stage)].extend(time_one(call) for _ in range(HOT_BLOCK))
    cold_us: dict[tuple[str, str], list[float]] = {key: [] for key in hot_us}
    for _ in range(cold):
        rng.shuffle(order)  # round-robin in a fresh order each round: drift hits every stage alike
        for name, stage in order:
            time.sleep(period_s)
            cold_us[(name, stage)].append(time_one(plans[name][stage][0]))
    for name, plan in plans.items():
        model, fields = message_fields()[name]
        size = len(codec.encode(model.build(**fields)))
        print(f"\n{name} ({size} B on the wire)")
        print(f"  {'stage':<16}{'hot p50':>9}{'hot p99':>9}{'cold p50':>10}{'cold p99':>10}   ratio p50 to baseline (hot / cold)")
        for stage, (_, base) in plan.items():
            h, c = np.percentile(hot_us[(name, stage)], [50, 99]), np.percentile(cold_us[(name, stage)], [50, 99]) if cold else (np.nan,) * 2
            ratio = ""
            if base is not None:
                hb, cb = np.median(hot_us[(name, base)]), np.median(cold_us[(name, base)]) if cold else np.nan
                ratio = f"{h[0] / hb:5.2f}x / {c[0] / cb:5.2f}x {base}"
            print(f"  {stage:<16}{h[0]:>9.1f}{h[1]:>9.1f}{c[0]:>10.1f}{c[1]:>10.1f}   {ratio}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hot", type=int, default=3000, help="calls per stage, in back-to-back blocks of 50")
    parser.add_argument("--cold", type=int, default=300, help="rounds of one call per stage every --period-ms (0: hot only)")
    parser.add_argument("--period-ms", type=float, default=2.0)
    parser.add_argument("--only", nargs="*", choices=list(message_fields()), help="messages to run (default: all four)")
    args = parser.parse_args(argv)
    gc.collect()
    print(f"µs per call; hot: {args.hot} calls per stage in blocks of {HOT_BLOCK}; cold: {args.cold} rounds, one call every {args.period_ms:g} ms")
    run(args.hot, args.cold, args.period_ms * 1e-3, args.only)
    return 0


if __name__ == "__main__":
    sys.exit(main())
