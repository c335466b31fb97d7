"""Start the embedded zenoh router and every service of the stack; restart any that dies; Ctrl-C stops all."""

from __future__ import annotations

import argparse

from shared.launcher import EndpointInUse, Supervisor
from shared.stack import launches


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", choices=["all", "control", "training"], default="all", help="which host's services (default all)")
    p.add_argument("--only", default="", help="comma-separated service names to start (default: all of the host's)")
    p.add_argument("--connect", action="append", default=[], help="the router connects to another host's router")
    p.add_argument("--no-router", action="store_true", help="use a router that is already running at --router")


def run(args: argparse.Namespace) -> int:
    only = [s for s in args.only.split(",") if s]
    try:
        selected = launches(args.host, only)
    except KeyError as exc:
        print(f"mimic up: {exc.args[0]}")
        return 2
    supervisor = Supervisor(args.router, args.root)
    if not args.no_router:
        supervisor.add_router(args.connect)
    for launch in selected:
        supervisor.add(launch)
    try:
        supervisor.run()
    except EndpointInUse as exc:
        print(f"mimic up: {exc}")
        return 2
    return 0
