"""Record bus traffic into an MCAP file (mimic's own format; `mimic replay` reads it back)."""

from __future__ import annotations

import argparse
import signal
import threading
import time

from shared.cli.busclient import open_client
from shared.errors import DecodeError
from shared.keys import TOPICS, Keys
from shared.lifeline import wait_interruptibly
from shared.recording import RecordingWriter


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("out", help="the .mcap file to write")
    p.add_argument("--topics", nargs="*", default=None, help=f"topics to record (default all): {' '.join(TOPICS)}")
    p.add_argument("--duration", type=_positive_s, default=None, help="stop after this many seconds (default: Ctrl-C, SIGTERM or SIGHUP)")


def _positive_s(text: str) -> float:
    value = float(text)
    if not value > 0:  # also NaN
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


def run(args: argparse.Namespace) -> int:
    keys = Keys(args.root)
    topics = args.topics or list(TOPICS)
    unknown = [t for t in topics if t not in TOPICS]
    if unknown:
        print(f"mimic record: unknown topics {unknown}; topics are: {' '.join(TOPICS)}")
        return 2
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):  # each closes the file (a closed terminal too)
        signal.signal(sig, lambda *_: stop.set())
    lock = threading.Lock()
    skipped = 0
    with open_client(args.router) as session, RecordingWriter(args.out) as writer:  # no router: no empty file

        def on_sample(sample, topic: str) -> None:
            nonlocal skipped
            with lock:
                try:
                    writer.write_raw(topic, sample.payload.to_bytes(), time.time())
                except DecodeError:
                    skipped += 1

        subs = [session.declare_subscriber(keys.topic(t), lambda s, t=t: on_sample(s, t)) for t in topics]
        print(f"recording {', '.join(topics)} to {args.out} (Ctrl-C to stop)")
        wait_interruptibly(stop, args.duration)  # Ctrl-C stops it whichever thread the kernel gives the signal
        for s in subs:
            s.undeclare()
        with lock:
            count = writer.count
    print(f"wrote {count} messages to {args.out}; skipped {skipped} invalid")
    return 0
