"""Container healthcheck: ``python -m shared.healthcheck <service>`` exits 0 when the service reports ok.

Asks ``<root>/service/<service>/health`` through this host's router (MIMIC_ROUTER, MIMIC_ROOT).
``python -m shared.healthcheck --router`` exits 0 when a client session opens on MIMIC_ROUTER (the
router containers' check: in its own container the default tcp/127.0.0.1:7447 is the router itself).
"""

from __future__ import annotations

import json
import sys

from shared.cli.busclient import NoRouter, open_client
from shared.keys import Keys
from shared.settings import ServiceSettings


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    usage = "usage: python -m shared.healthcheck <service> | --router"
    if len(args) == 1 and args[0] in ("-h", "--help"):
        print(f"{usage}\n{__doc__}")
        return 0
    if len(args) != 1 or (args[0].startswith("-") and args[0] != "--router"):
        print(usage, file=sys.stderr)
        return 2
    settings = ServiceSettings(instance="healthcheck")
    try:
        session = open_client(settings.router)
    except NoRouter as exc:  # one line for `docker inspect`'s health log, not a traceback
        print(f"{args[0]}: {exc}", file=sys.stderr)
        return 1
    with session:
        if args[0] == "--router":
            print(f"router at {settings.router} answers")
            return 0
        for reply in session.get(Keys(settings.root).service_health(args[0]), timeout=3):
            if reply.ok:
                health = json.loads(reply.ok.payload.to_bytes())
                print(json.dumps(health))
                return 0 if health.get("status") == "ok" else 1
    print(f"{args[0]}: no health reply", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
