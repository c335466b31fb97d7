"""Benchmark one bus hop through the embedded router for a skeleton-frame-sized message.

Publisher (this process) -> zenoh router (its own process) -> subscriber (its own process), at
30, 100 and 500 Hz. Two paths, measured in the same run:

* ``raw``   : bytes put by a zenoh publisher, stamp read in the subscriber's zenoh callback
              (the transport alone: the baseline);
* ``mimic`` : a SkeletonFrame built, validated and encoded by shared.bus.Publisher, decoded and
              validated by a shared.bus.Node and handed to the consumer's worker thread (the default
              delivery: what a service with real work per message sees; the bench's port is a FIFO one,
              ``latest=False``, so a late consumer shows as latency, not as dropped samples);
* ``inline``: the same, with the consumer called on zenoh's thread (``subscribe(..., inline=True)``,
              what balance-control and the simulation use for their mailbox inputs).

The router runs SCHED_FIFO at its default priority, the subscriber at ``--realtime-priority`` and
the publishing thread at ``--publisher-realtime-priority`` (both default 30, what capture-replay,
motion-mapping and balance-control ask for; 0 for the normal scheduler), as ``mimic up`` runs them
(shared/realtime.py); ``--router-realtime-priority 0`` for a normal router.
The subscriber's main thread waits for the end as a service's does (on an event, in 0.2 s slices);
``--subscriber-poll-ms 10`` makes it poll as the bench did before session 12, which cost the typed
paths ~0.05 ms at p99. Prints p50/p99/p99.9 latency and loss per path and rate, and the ratios of
medians to raw.
Where the typed path's time goes per stage: scripts/bench_codec.py.
Usage: .venv/bin/python scripts/bench_bus.py [--seconds 10] [--rates 30 100 500]
"""

from __future__ import annotations

import argparse
import contextlib
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import zenoh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shared.bus import Node, open_session, zenoh_config  # noqa: E402
from shared.contract import Contract, Port  # noqa: E402
from shared.messages import SkeletonFrame  # noqa: E402
from shared.realtime import permitted, set_realtime  # noqa: E402
from shared.lifeline import child_env, die_with_parent, wait_interruptibly  # noqa: E402
from shared.router import REALTIME_PRIORITY, wait_for_endpoint  # noqa: E402
from shared.settings import ServiceSettings  # noqa: E402

KEY = "mimic/capture/skeleton"
RAW_KEY = "bench/raw"
STOP = b"STOP"
MODES = ("raw", "mimic", "inline")
CONTRACT = Contract(
    name="bench", host="control", module="scripts.bench_bus", summary="bus benchmark", settings=ServiceSettings,
    consumes=(Port("capture/skeleton", latest=False),), produces=(Port("capture/skeleton"),),
)


def _frame_fields(i: int) -> dict:
    rng = np.random.default_rng(i)
    return dict(body_id=1, frame_index=i, positions_camera=tuple((rng.normal(0, 0.3, 75) + 2.0).tolist()), tracking=("tracked",) * 25)


def subscriber(endpoint: str, mode: str, out: str, realtime_priority: int, poll_ms: float = 0.0) -> None:
    """Child process: record one latency [s] per message until STOP. Its main thread waits as a
    service's does (Node.wait: in 0.2 s slices); ``poll_ms`` > 0 polls a flag that often instead (the
    bench before session 12: 10 ms)."""
    set_realtime(realtime_priority, "bench subscriber")  # before the session: zenoh's threads inherit it
    die_with_parent()  # a killed bench leaves no subscriber behind
    latencies: list[float] = []
    done = threading.Event()
    if mode == "raw":
        def on_sample(sample: zenoh.Sample) -> None:
            now = time.time_ns()
            payload = sample.payload.to_bytes()
            if payload == STOP:
                done.set()
                return
            latencies.append((now - struct.unpack_from("<q", payload)[0]) * 1e-9)

        session = zenoh.open(zenoh_config(endpoint))
        sub = session.declare_subscriber(RAW_KEY, on_sample)
        stop_sub = None
    else:
        settings = ServiceSettings(router=endpoint, instance="bench-sub")
        session = open_session(settings)
        node = Node(session, CONTRACT, settings)
        node.subscribe("capture/skeleton", lambda m: latencies.append(time.time() - m.header.stamp_s), inline=mode == "inline")

        def on_stop(sample: zenoh.Sample) -> None:
            done.set()

        stop_sub = session.declare_subscriber(RAW_KEY, on_stop)
        sub = None
    Path(out + ".ready").touch()
    if poll_ms > 0:
        while not done.is_set():
            time.sleep(poll_ms / 1e3)
    else:
        wait_interruptibly(done)
    time.sleep(0.05)
    np.save(out, np.array(latencies))
    for s in (sub, stop_sub):
        if s is not None:
            s.undeclare()
    session.close()


def publish(endpoint: str, mode: str, rate_hz: float, seconds: float, tmp: Path, realtime_priority: int,
            publisher_priority: int, poll_ms: float = 0.0) -> tuple[np.ndarray, int]:
    out = str(tmp / f"{mode}-{rate_hz:g}")
    child = subprocess.Popen([sys.executable, __file__, "--role", "sub", "--endpoint", endpoint, "--mode", mode, "--out", out,
                              "--realtime-priority", str(realtime_priority), "--subscriber-poll-ms", str(poll_ms)],
                             env=child_env())
    while not Path(out + ".ready").exists():
        time.sleep(0.01)
    time.sleep(0.5)
    n = int(rate_hz * seconds)
    # on its own thread: SCHED_FIFO applies to the calling thread (and those it starts, zenoh's), so the
    # main thread, which starts the subscriber processes, stays under the normal scheduler they start from
    sender = threading.Thread(target=_send, args=(endpoint, mode, rate_hz, n, publisher_priority))
    sender.start()
    sender.join()
    child.wait(30)
    return np.load(out + ".npy"), n


def _send(endpoint: str, mode: str, rate_hz: float, n: int, priority: int) -> None:
    set_realtime(priority, "bench publisher")  # before the session: zenoh's threads inherit it
    fields = [_frame_fields(i) for i in range(min(n, 64))]
    size = len(SkeletonFrame.build(**fields[0]).model_dump_json())
    with zenoh.open(zenoh_config(endpoint)) as session:
        raw_pub = session.declare_publisher(RAW_KEY)
        if mode != "raw":
            settings = ServiceSettings(router=endpoint, instance="bench-pub")
            node = Node(session, CONTRACT, settings)
            pub = node.publisher("capture/skeleton")
        padding = b"\x00" * size
        period = 1.0 / rate_hz
        t0 = time.perf_counter()
        for i in range(n):
            deadline = t0 + i * period
            if (wait := deadline - time.perf_counter()) > 0:
                time.sleep(wait)  # sleep, never spin: a spinning publisher takes one of two cores from the router and subscriber
            if mode == "raw":
                raw_pub.put(struct.pack("<q", time.time_ns()) + padding)
            else:
                pub.send(**fields[i % len(fields)])
        time.sleep(0.3)
        raw_pub.put(STOP)
        time.sleep(0.2)  # the subscriber saves and leaves before this session closes
        if mode != "raw":
            node.close()


@contextlib.contextmanager
def private_router(priority: int) -> Iterator[str]:
    """A router of its own (``python -m shared.router`` at SCHED_FIFO ``priority``) on a free local
    port for the benchmark's length; yields its endpoint."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{s.getsockname()[1]}"
    router = subprocess.Popen([sys.executable, "-m", "shared.router", "--listen", endpoint,
                               "--realtime-priority", str(priority)], cwd=ROOT, stderr=subprocess.DEVNULL,
                              env=child_env())  # a killed bench leaves no SCHED_FIFO router behind
    try:
        wait_for_endpoint(endpoint, 15)
        yield endpoint
    finally:
        router.terminate()
        router.wait(10)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rates", type=float, nargs="*", default=[30.0, 100.0, 500.0])
    parser.add_argument("--realtime-priority", type=int, default=30, help="the subscriber's SCHED_FIFO priority (0: normal)")
    parser.add_argument("--router-realtime-priority", type=int, default=REALTIME_PRIORITY, help="the router's (0: normal)")
    parser.add_argument("--publisher-realtime-priority", type=int, default=30,
                        help="the publishing thread's (0: normal); capture-replay, the stack's first publisher, asks for 30")
    parser.add_argument("--subscriber-poll-ms", type=float, default=0.0,
                        help="the subscriber's main thread polls for the end this often [ms] instead of waiting as a "
                             "service does (0, default); 10 is the bench before session 12")
    parser.add_argument("--role", choices=["main", "sub"], default="main", help=argparse.SUPPRESS)
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    parser.add_argument("--mode", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "sub":
        subscriber(args.endpoint, args.mode, args.out, args.realtime_priority, args.subscriber_poll_ms)
        return 0
    with private_router(args.router_realtime_priority) as endpoint:
        payload = len(SkeletonFrame.build(**_frame_fields(0)).model_dump_json())
        print(f"one hop through the router ({endpoint}), skeleton frame ≈ {payload} B as JSON; {args.seconds:g} s per rate; "
              f"SCHED_FIFO priority router {args.router_realtime_priority}, subscriber {args.realtime_priority}, "
              f"publisher {args.publisher_realtime_priority} "
              f"({'permitted' if permitted() else 'NOT permitted here: all run under the normal scheduler'})")
        print(f"{'path':<6}{'rate Hz':>8}{'sent':>7}{'lost %':>8}{'p50 ms':>9}{'p99 ms':>9}{'p99.9 ms':>10}{'max ms':>9}")
        with tempfile.TemporaryDirectory() as tmp:
            medians: dict[tuple[str, float], float] = {}
            for rate in args.rates:
                for mode in MODES:
                    lat, sent = publish(endpoint, mode, rate, args.seconds, Path(tmp), args.realtime_priority,
                                        args.publisher_realtime_priority, args.subscriber_poll_ms)
                    ms = lat * 1e3
                    p50, p99, p999 = np.percentile(ms, [50, 99, 99.9]) if len(ms) else (np.nan,) * 3
                    medians[(mode, rate)] = p50
                    print(f"{mode:<6}{rate:>8g}{sent:>7}{100 * (1 - len(lat) / sent):>8.2f}{p50:>9.3f}{p99:>9.3f}{p999:>10.3f}{ms.max():>9.3f}")
            for rate in args.rates:
                print(f"median ratio at {rate:g} Hz: mimic/raw {medians[('mimic', rate)] / medians[('raw', rate)]:.2f}x, "
                      f"inline/raw {medians[('inline', rate)] / medians[('raw', rate)]:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
