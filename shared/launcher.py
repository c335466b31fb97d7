"""Supervises the embedded router and the services as child processes: restart with backoff, clean stop.

Children are started from the thread that calls ``start``/``poll`` (``run``: the caller's), which
must outlive them: each child asks to be stopped when that thread ends (shared.lifeline)."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from shared.errors import MimicError
from shared.lifeline import child_env
from shared.router import endpoint_in_use, wait_for_endpoint
from shared.settings import EXIT_CONFIG
from shared.stack import Launch

log = logging.getLogger("mimic.up")
BACKOFF_S = (1.0, 2.0, 4.0, 8.0, 16.0, 30.0)
STABLE_AFTER_S = 30.0


class EndpointInUse(MimicError):
    """The router's endpoint is taken already."""

    def __init__(self, endpoint: str) -> None:
        super().__init__(f"{endpoint} is in use already (another `mimic up`? `mimic status --router {endpoint}` "
                         "lists what runs there); give this stack its own with --router tcp/127.0.0.1:<port>, or "
                         "add services to the running one with --no-router --only <names>")
        self.endpoint = endpoint


def exit_text(code: int) -> str:
    """'exited with 1', or 'was killed by SIGKILL' for a negative Popen return code."""
    if code < 0:
        try:
            return f"was killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"was killed by signal {-code}"
    return f"exited with {code}"


@dataclass
class Child:
    name: str
    command: list[str]
    proc: subprocess.Popen | None = None
    started: float = 0.0
    restarts: int = 0
    next_start: float = 0.0
    failures: int = field(default=0)
    given_up: bool = False  # exited with EXIT_CONFIG: its settings are invalid, a restart fails the same way


class Supervisor:
    """Starts children, restarts any that dies (1, 2, 4 … 30 s backoff, logged), stops them all on request."""

    def __init__(self, endpoint: str, root: str = "mimic", python: str = sys.executable, env: dict | None = None) -> None:
        self.endpoint = endpoint
        self.root = root
        self.python = python
        self.env = {**os.environ, **(env or {}), "MIMIC_ROUTER": endpoint, "MIMIC_ROOT": root}
        self.children: list[Child] = []
        self._stop = threading.Event()

    def add_router(self, connect: list[str] = ()) -> None:
        cmd = [self.python, "-m", "shared.router", "--listen", self.endpoint]
        for c in connect:
            cmd += ["--connect", c]
        self.children.append(Child("router", cmd))

    def add(self, launch: Launch) -> None:
        self.children.append(Child(launch.name, launch.command(self.python)))

    def _spawn(self, child: Child) -> None:
        child.proc = subprocess.Popen(child.command, env=child_env(self.env), start_new_session=True)
        child.started = time.monotonic()
        log.info("started %s (pid %d)", child.name, child.proc.pid)

    def start(self) -> None:
        """Start every child, the router first (then wait for its port).

        Raises:
            EndpointInUse: this supervisor's router would listen where something already does (a
                second ``mimic up``: its services would join the first stack's, two of each).
        """
        if any(c.name == "router" for c in self.children) and endpoint_in_use(self.endpoint):
            raise EndpointInUse(self.endpoint)
        for child in self.children:
            self._spawn(child)
            if child.name == "router":
                wait_for_endpoint(self.endpoint, 15)

    def poll(self) -> None:
        """Restart children that died, after their backoff."""
        now = time.monotonic()
        for child in self.children:
            if child.given_up:
                continue
            if child.proc is None:
                if now >= child.next_start:
                    self._spawn(child)
                continue
            code = child.proc.poll()
            if code is None:
                if now - child.started > STABLE_AFTER_S:
                    child.failures = 0
                continue
            child.proc = None
            if code == EXIT_CONFIG:
                child.given_up = True
                log.error("%s has invalid settings (its message is above); not restarted: fix them and start it "
                          "with `mimic up --no-router --only %s --router %s`", child.name, child.name, self.endpoint)
                continue
            delay = BACKOFF_S[min(child.failures, len(BACKOFF_S) - 1)]
            child.failures += 1
            child.restarts += 1
            child.next_start = now + delay
            log.warning("%s %s; restarting in %.0f s (restart %d)", child.name, exit_text(code), delay, child.restarts)

    def run(self) -> None:
        """Start everything and supervise until SIGINT/SIGTERM/SIGHUP (a closed terminal, a dropped ssh
        session). Killed outright, the children stop by themselves (shared.lifeline)."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, lambda *_: self._stop.set())
        self.start()
        log.info("stack up on %s (root %r): %s", self.endpoint, self.root, ", ".join(c.name for c in self.children))
        while not self._stop.wait(0.2):
            self.poll()
        self.stop()

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM the services, then the router; SIGKILL whatever is left after ``timeout_s``."""
        self._stop.set()
        services = [c for c in self.children if c.name != "router"]
        routers = [c for c in self.children if c.name == "router"]
        for group in (services, routers):
            for child in group:
                if child.proc is not None and child.proc.poll() is None:
                    child.proc.terminate()
            deadline = time.monotonic() + timeout_s
            for child in group:
                if child.proc is None:
                    continue
                try:
                    child.proc.wait(max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    log.warning("%s did not stop; killing it", child.name)
                    child.proc.kill()
                    child.proc.wait(5)
        log.info("stack stopped")
