"""The service pattern's shared entry: logging, settings from CLI/env, a node in a ``with`` block."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

import zenoh

from shared.bus import Node, open_session
from shared.contract import Contract
from shared.lifeline import die_with_parent
from shared.realtime import set_realtime
from shared.settings import ServiceSettings


def configure_logging(name: str, level: str) -> None:
    logging.basicConfig(level=level.upper(), format=f"%(asctime)s {name} %(levelname)s %(message)s")


@contextlib.contextmanager
def service_node(contract: Contract, settings: ServiceSettings, *, signals: bool = True) -> Iterator[Node]:
    """Open a session and a node for ``contract``; stop on SIGINT/SIGTERM; close both on exit.

    The scheduling policy is set first (``settings.realtime_priority``), so zenoh's threads, which
    the session starts, inherit it; the node's health detail reports it under ``scheduling``. When
    the service declares itself ready, what it built while starting is frozen out of the garbage
    collector (``Node.ready``).
    """
    configure_logging(contract.name, settings.log_level)
    if signals:  # started by mimic up: stop when it ends, however it ends, also while still connecting
        die_with_parent()
    scheduling = set_realtime(settings.realtime_priority, contract.name)
    try:
        session = open_session(settings)
    except zenoh.ZError as exc:  # no router there: one line, not a traceback (mimic up restarts it with back-off)
        logging.getLogger(f"mimic.{contract.name}").error(
            "no zenoh router at %s (%s); exiting", settings.router, str(exc).split(" at /", 1)[0].strip())
        raise SystemExit(1) from None
    with session:
        node = Node(session, contract, settings)
        node.scheduling = scheduling
        node.freeze_gc_on_ready = True  # Node.ready: start-up's objects leave the garbage collector's reach
        if signals:
            node.handle_signals()
        try:
            yield node
        finally:
            node.close()
