"""``mimic``: the user's command line (up, replay, record, status, …)."""

from __future__ import annotations

import argparse
import logging
import signal
import sys

from shared.cli import imitate, reach, record, replay, status, train, up
from shared.errors import MimicError
from shared.router import DEFAULT_ENDPOINT

COMMANDS = {"up": up, "replay": replay, "record": record, "status": status, "train": train, "reach": reach, "imitate": imitate}


def bus_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--router", default=DEFAULT_ENDPOINT, help=f"zenoh router endpoint (default {DEFAULT_ENDPOINT})")
    parser.add_argument("--root", default="mimic", help="key-expression root of the stack (default mimic)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mimic", description="robots that move like people — the mimic stack")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module in COMMANDS.items():
        p = sub.add_parser(name, help=module.__doc__.splitlines()[0], description=module.__doc__)
        if getattr(module, "USES_BUS", True):  # mimic train works offline: no --router/--root to offer
            bus_options(p)
        module.add_arguments(p)
        p.set_defaults(run=module.run)
    return parser


def _interrupt(signum: int, _frame) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s mimic %(levelname)s %(message)s")
    # SIGTERM (kill, a supervisor) and SIGHUP (a closed terminal, a dropped ssh session) end a command
    # the way Ctrl-C does: its own clean-up runs (a replay is stopped, a recording closed, a training
    # checkpointed); a command that handles them itself (mimic up, mimic record) sets its own handlers
    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, _interrupt)
    try:
        return int(args.run(args) or 0)
    except MimicError as exc:  # a reason for the user, not a traceback (no router, no service, a refusal)
        print(f"mimic {args.command}: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # a command with nothing of its own to clean up
        print(f"mimic {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
