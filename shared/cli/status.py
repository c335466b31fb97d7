"""List the running services (liveliness) and print each one's health."""

from __future__ import annotations

import argparse
import json
from collections import Counter

import zenoh

from shared.cli.busclient import open_client
from shared.keys import Keys


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the health reports as JSON lines")


def run(args: argparse.Namespace) -> int:
    keys = Keys(args.root)
    with open_client(args.router) as session:
        tokens = sorted(str(r.ok.key_expr) for r in session.liveliness().get(f"{keys.root}/service/**", timeout=3) if r.ok)
        if not tokens:
            print(f"no mimic service is running under {keys.root!r} at {args.router}")
            return 1
        # every instance's reply: zenoh's default consolidation keeps one reply per key, which hid a second
        # instance of a service (two balance controllers driving one robot looked like one)
        reports = [json.loads(r.ok.payload.to_bytes()) for r in session.get(
            f"{keys.root}/service/*/health", timeout=3, consolidation=zenoh.ConsolidationMode.NONE) if r.ok]
    if args.json:
        for report in reports:
            print(json.dumps(report))
        return 0
    print(f"{'service':<22}{'instance':<28}{'status':<10}{'up [s]':>8}{'in':>9}{'out':>9}{'rejected':>10}  scheduling")
    for report in sorted(reports, key=lambda r: r["service"]):
        print(
            f"{report['service']:<22}{report['instance']:<28}{report['status']:<10}{report['uptime_s']:>8.0f}"
            f"{sum(report['messages_in'].values()):>9}{sum(report['messages_out'].values()):>9}{sum(report['rejected'].values()):>10}"
            f"  {_scheduling(report['detail'].get('scheduling'))}"
        )
        if report["last_error"]:
            print(f"  last error: {report['last_error']}")
    instances = Counter(t.split("/service/", 1)[1].split("/", 1)[0] for t in tokens)
    for service, n in sorted(instances.items()):
        if n > 1:
            print(f"warning: {n} instances of {service} are running (one per robot is expected); stop the extra one")
    answered = {(r["service"], r["instance"]) for r in reports}
    for token in tokens:
        service, _, instance = token.split("/service/", 1)[1].partition("/")
        if (service, instance) not in answered:
            print(f"warning: {service} ({instance}) is alive but did not answer its health query within 3 s")
    return 0


def _scheduling(report: dict | None) -> str:
    """``FIFO 30``, ``normal``, or ``normal (FIFO 30 not permitted)`` from a health detail's scheduling report."""
    if not report:
        return "?"
    got = "normal" if report["policy"] == "SCHED_OTHER" else f"{report['policy'].removeprefix('SCHED_')} {report['priority']}"
    return f"{got} (FIFO {report['requested']} not permitted)" if report.get("error") else got
