"""The service pattern's shared entry: logging, settings from CLI/env, a node in a ``with`` block."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Iterator

from shared.bus import Node, open_session
from shared.contract import Contract
from shared.settings import ServiceSettings


def configure_logging(name: str, level: str) -> None:
    logging.basicConfig(level=level.upper(), format=f"%(asctime)s {name} %(levelname)s %(message)s")


@contextlib.contextmanager
def service_node(contract: Contract, settings: ServiceSettings, *, signals: bool = True) -> Iterator[Node]:
    """Open a session and a node for ``contract``; stop on SIGINT/SIGTERM; close both on exit."""
    configure_logging(contract.name, settings.log_level)
    with open_session(settings) as session:
        node = Node(session, contract, settings)
        if signals:
            node.handle_signals()
        try:
            yield node
        finally:
            node.close()
