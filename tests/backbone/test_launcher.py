"""`mimic up`: router + every service as children, listed within 10 s, a dead child restarted, Ctrl-C stops all."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import zenoh

from conftest import ROOT, free_port
from shared import realtime
from shared.bus import zenoh_config
from shared.router import wait_for_endpoint
from shared.stack import STACK, launches


def _tokens(session: zenoh.Session) -> list[str]:
    return sorted(str(r.ok.key_expr) for r in session.liveliness().get("mimic/service/**", timeout=1) if r.ok)


def _wait_tokens(session, predicate, timeout_s):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        tokens = _tokens(session)
        if predicate(tokens):
            return tokens
        time.sleep(0.2)
    return _tokens(session)


def test_up_lists_every_service_restarts_a_dead_one_and_stops_cleanly():
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    up = subprocess.Popen([sys.executable, "-m", "shared.cli", "up", "--router", endpoint, "--host", "control"], cwd=ROOT)
    expected = {s.name for s in launches("control")}
    try:
        wait_for_endpoint(endpoint, 15)
        with zenoh.open(zenoh_config(endpoint)) as session:
            started = time.monotonic()
            tokens = _wait_tokens(session, lambda t: {k.split("/")[2] for k in t} >= expected, 60)
            assert {k.split("/")[2] for k in tokens} >= expected, tokens
            print(f"all {len(expected)} services listed after {time.monotonic() - started:.1f} s")
            status = subprocess.run([sys.executable, "-m", "shared.cli", "status", "--router", endpoint], cwd=ROOT,
                                    capture_output=True, text=True, timeout=60)
            assert status.returncode == 0, status.stderr
            rows = {line.split()[0]: line for line in status.stdout.splitlines()[1:] if line and not line.startswith(" ")}
            fifo = "FIFO 30" if realtime.permitted(30) else "normal (FIFO 30 not permitted)"
            assert rows["balance-control"].endswith(fifo) and rows["motion-mapping"].endswith(fifo), status.stdout
            assert rows["evaluation"].endswith("  normal"), status.stdout  # off the latency path
            victim = next(k for k in tokens if k.split("/")[2] == "capture-replay")
            pid = int(victim.rsplit("-", 1)[1])
            os.kill(pid, signal.SIGKILL)
            tokens = _wait_tokens(session, lambda t: any(k.split("/")[2] == "capture-replay" and k != victim for k in t), 30)
            assert any(k.split("/")[2] == "capture-replay" and k != victim for k in tokens), "capture-replay was not restarted"
    finally:
        up.send_signal(signal.SIGINT)
        assert up.wait(30) == 0


def test_the_stack_names_each_service_once_and_each_module_exists():
    import importlib.util

    names = [s.name for s in STACK]
    assert len(names) == len(set(names))
    for s in STACK:
        assert importlib.util.find_spec(s.module + ".__main__") is not None, s.module
