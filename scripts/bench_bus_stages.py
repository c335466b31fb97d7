"""Where one typed bus hop's time goes, stage by stage, with zenoh's express flag on and off.

Publisher (a thread of this process, SCHED_FIFO 30) -> router (its own process, priority 40) ->
subscriber (its own process, priority 30, inline delivery as balance-control and the simulation
use), a SkeletonFrame at ``--rate`` Hz for ``--seconds`` per run. Each message's times, joined by
sequence number across the two processes (same host, same clock):

* ``build+encode``: header stamp -> the put starts (``Message.build`` validates, the codec encodes);
* ``put``: the zenoh put call itself;
* ``transit``: the put starts -> the subscriber's decode starts (zenoh in the publisher, the TCP
  hops through the router, zenoh and the GIL in the subscriber);
* ``decode``: the decode starts -> the consumer has the message (unpack, header check, validation);
* ``hop``: header stamp -> consumer, what ``scripts/bench_bus.py`` reports as the inline path.

Runs alternate express on / off (``shared.bus.Publisher``'s ``express``, off by default: on, a
message is never held back to be batched), so the pairs see the same machine. Prints p50 / p99 per
stage and run, then the medians over the runs.

Usage: .venv/bin/python scripts/bench_bus_stages.py [--pairs 3] [--seconds 8] [--rate 500]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

import bench_bus as bb  # noqa: E402  (the bench's contract, frames and stop key)
from shared import codec  # noqa: E402
from shared.bus import Node, zenoh_config  # noqa: E402
from shared.realtime import set_realtime  # noqa: E402
from shared.router import REALTIME_PRIORITY  # noqa: E402
from shared.settings import ServiceSettings  # noqa: E402

STAGES = ("build+encode", "put", "transit", "decode", "hop")
WARMUP = 200  # messages left out of each run's figures


def subscriber(endpoint: str, out: str) -> None:
    """Child process: (seq, header stamp, decode start, consumer) per message until the stop key."""
    set_realtime(30, "bench subscriber")  # before the session: zenoh's threads inherit it
    rows: list[tuple[int, float, float, float]] = []
    started = [0.0]
    unpack = codec.unpack

    def timed_unpack(payload: bytes):  # Node's on_sample calls codec.unpack first
        started[0] = time.time()
        return unpack(payload)

    codec.unpack = timed_unpack
    done = threading.Event()
    with zenoh.open(zenoh_config(endpoint)) as session:
        node = Node(session, bb.CONTRACT, ServiceSettings(router=endpoint, instance="stages-sub"))
        node.subscribe("capture/skeleton", lambda m: rows.append((m.header.seq, m.header.stamp_s, started[0], time.time())),
                       inline=True)
        session.declare_subscriber(bb.RAW_KEY, lambda sample: done.set())
        Path(out + ".ready").touch()
        done.wait()
        time.sleep(0.05)
        np.save(out, np.array(rows))
        node.close()


def publish(endpoint: str, n: int, rate_hz: float, express: bool, out: str) -> None:
    """Thread: n SkeletonFrames at rate_hz; (put start, put end) per sequence number."""
    set_realtime(30, "bench publisher")
    fields = [bb._frame_fields(i) for i in range(64)]
    times = np.zeros((n, 2))
    with zenoh.open(zenoh_config(endpoint)) as session:
        stop = session.declare_publisher(bb.RAW_KEY)
        node = Node(session, bb.CONTRACT, ServiceSettings(router=endpoint, instance="stages-pub"))
        pub = node.publisher("capture/skeleton", express=express)
        inner, seq = pub._pub, [0]

        class Timed:  # the zenoh publisher with its put timed
            def put(self, payload: bytes) -> None:
                t = time.time()
                inner.put(payload)
                times[seq[0]] = t, time.time()
                seq[0] += 1

        pub._pub = Timed()
        t0 = time.perf_counter()
        for i in range(n):
            if (wait := t0 + i / rate_hz - time.perf_counter()) > 0:
                time.sleep(wait)
            pub.send(**fields[i % len(fields)])
        time.sleep(0.3)
        stop.put(bb.STOP)
        time.sleep(0.2)
        pub._pub = inner
        node.close()
    np.save(out, times)


def run(endpoint: str, n: int, rate_hz: float, express: bool, tmp: Path, k: int) -> dict[str, np.ndarray]:
    sub_out, pub_out = str(tmp / f"sub{k}"), str(tmp / f"pub{k}")
    child = subprocess.Popen([sys.executable, __file__, "--role", "sub", "--endpoint", endpoint, "--out", sub_out])
    while not Path(sub_out + ".ready").exists():
        time.sleep(0.01)
    time.sleep(0.5)
    sender = threading.Thread(target=publish, args=(endpoint, n, rate_hz, express, pub_out))
    sender.start()
    sender.join()
    child.wait(30)
    sub, pub = np.load(sub_out + ".npy"), np.load(pub_out + ".npy")
    sub = sub[sub[:, 0] >= WARMUP]
    seq = sub[:, 0].astype(int)
    stamp, decode_start, consumer = sub[:, 1], sub[:, 2], sub[:, 3]
    put_start, put_end = pub[seq, 0], pub[seq, 1]
    return {"build+encode": put_start - stamp, "put": put_end - put_start, "transit": decode_start - put_start,
            "decode": consumer - decode_start, "hop": consumer - stamp, "lost": np.array([n - WARMUP - len(seq)])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pairs", type=int, default=3, help="express on/off pairs")
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--rate", type=float, default=500.0)
    parser.add_argument("--role", choices=["main", "sub"], default="main", help=argparse.SUPPRESS)
    parser.add_argument("--endpoint", help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "sub":
        subscriber(args.endpoint, args.out)
        return 0
    n = int(args.rate * args.seconds)
    summary: dict[bool, list[dict[str, tuple[float, float]]]] = {True: [], False: []}
    with bb.private_router(REALTIME_PRIORITY) as endpoint:
        print(f"SkeletonFrame at {args.rate:g} Hz, {args.seconds:g} s a run, {args.pairs} express on/off pairs; p50 / p99 [ms]")
        print(f"{'run':<14}" + "".join(f"{s:>18}" for s in STAGES) + f"{'lost':>6}")
        with tempfile.TemporaryDirectory() as tmp:
            k = 0
            for _ in range(args.pairs):
                for express in (True, False):
                    res = run(endpoint, n, args.rate, express, Path(tmp), k)
                    k += 1
                    row = {s: tuple(np.percentile(res[s] * 1e3, [50, 99])) for s in STAGES}
                    summary[express].append(row)
                    print(f"{'express ' + ('on' if express else 'off'):<14}" + "".join(f"{a:>9.3f}/{b:<8.3f}" for a, b in row.values())
                          + f"{int(res['lost'][0]):>6}")
        for express in (True, False):
            med = {s: np.median([r[s] for r in summary[express]], axis=0) for s in STAGES}
            print(f"{'median ' + ('on' if express else 'off'):<14}" + "".join(f"{a:>9.3f}/{b:<8.3f}" for a, b in med.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
