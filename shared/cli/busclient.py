"""What the user commands share: a client session and JSON requests to a service."""

from __future__ import annotations

import json
from typing import Any

import zenoh

from shared.bus import zenoh_config
from shared.errors import MimicError
from shared.keys import Keys


class NoService(MimicError):
    """No instance of a service answered a request."""


def open_client(router: str) -> zenoh.Session:
    return zenoh.open(zenoh_config(router))


def request(session: zenoh.Session, keys: Keys, service: str, verb: str, body: dict[str, Any], timeout_s: float = 5.0) -> Any:
    """Send one JSON request; return its result.

    Raises:
        NoService: nobody answered within ``timeout_s``.
        MimicError: the service refused the request (its reason).
    """
    key = keys.service_request(service, verb)
    for reply in session.get(key, payload=json.dumps(body).encode(), timeout=timeout_s):
        if reply.ok:
            answer = json.loads(reply.ok.payload.to_bytes())
            if not answer.get("ok"):
                raise MimicError(f"{service} refused: {answer.get('error')}")
            return answer.get("result")
    raise NoService(f"no {service} service answered on {key}; is the stack running (`mimic up`)?")
