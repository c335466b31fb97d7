"""The embedded zenoh router: ``python -m shared.router`` runs one in its own process (no zenohd needed).

The eclipse-zenoh Python package is a full router when its session mode is ``router``; compose
runs one per host and connects them (``--connect`` the other host's router).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import socket
import threading
import time

import zenoh

from shared.lifeline import die_with_parent, wait_interruptibly
from shared.realtime import set_realtime

log = logging.getLogger("mimic.router")
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
REALTIME_PRIORITY = 40  # above the services: every hop passes through the router (shared.realtime)


def router_config(listen: list[str], connect: list[str] = ()) -> zenoh.Config:
    config = zenoh.Config()
    config.insert_json5("mode", '"router"')
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def tcp_address(endpoint: str) -> tuple[str, int]:
    """``tcp/host:port`` -> (host, port)."""
    proto, _, address = endpoint.partition("/")
    host, _, port = address.rpartition(":")
    if proto != "tcp" or not host or not port.isdigit():
        raise ValueError(f"endpoint {endpoint!r} is not of the form tcp/<host>:<port>")
    return host.strip("[]"), int(port)


def wait_for_endpoint(endpoint: str, timeout_s: float = 10.0) -> None:
    """Block until something accepts TCP connections at ``endpoint``.

    Raises:
        TimeoutError: nothing listens there within ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while not endpoint_in_use(endpoint):
        if time.monotonic() > deadline:
            raise TimeoutError(f"no zenoh router at {endpoint} after {timeout_s:.0f} s")
        time.sleep(0.05)


def endpoint_in_use(endpoint: str) -> bool:
    """Something accepts TCP connections at ``endpoint`` already (another router, another program)."""
    host, port = tcp_address(endpoint)
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m shared.router", description=__doc__.splitlines()[0])
    parser.add_argument("--listen", action="append", help=f"endpoint to listen on (default {DEFAULT_ENDPOINT})")
    parser.add_argument("--connect", action="append", default=[], help="another router to connect to")
    parser.add_argument("--realtime-priority", type=int, choices=range(100), metavar="0-99",
                        default=int(os.environ.get("MIMIC_ROUTER_REALTIME_PRIORITY", REALTIME_PRIORITY)),
                        help=f"SCHED_FIFO priority of the router's threads, 0 for the normal scheduler "
                        f"(default {REALTIME_PRIORITY}, env MIMIC_ROUTER_REALTIME_PRIORITY)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s router %(levelname)s %(message)s")
    scheduling = set_realtime(args.realtime_priority, "router")
    listen = args.listen or [DEFAULT_ENDPOINT]
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    die_with_parent()  # started by mimic up / a bench: stop when it ends, however it ends
    try:
        session = zenoh.open(router_config(listen, args.connect))
    except zenoh.ZError as exc:  # the port taken, an address not here: say which, not a traceback
        log.error("cannot listen on %s: %s", ", ".join(listen), str(exc).split(" at /", 1)[0])
        raise SystemExit(1) from None
    with session:
        log.info("zenoh router listening on %s%s (%s %d)", ", ".join(listen), f", connecting to {args.connect} (retried until they answer)" if args.connect else "",
                 scheduling["policy"], scheduling["priority"])
        wait_interruptibly(stop)  # a signal given to one of zenoh's threads still stops it
    log.info("router stopped")


if __name__ == "__main__":
    main()
