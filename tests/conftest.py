"""Shared fixtures: a real zenoh router in its own process, client sessions, service processes."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from shared.bus import zenoh_config
from shared.lifeline import child_env
from shared.router import wait_for_endpoint

ROOT = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def router() -> Iterator[str]:
    """Endpoint of an embedded zenoh router running as its own process for the whole session."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([sys.executable, "-m", "shared.router", "--listen", endpoint], cwd=ROOT,
                            env=child_env())  # a killed test run leaves no router behind
    try:
        wait_for_endpoint(endpoint, 15)
        yield endpoint
    finally:
        proc.terminate()
        proc.wait(10)


@pytest.fixture(scope="module")
def bus(router: str) -> Iterator[zenoh.Session]:
    """A session shared by one test module (its module-scoped services' fixtures use it)."""
    s = zenoh.open(zenoh_config(router))
    yield s
    s.close()


@pytest.fixture
def session(router: str) -> Iterator[zenoh.Session]:
    s = zenoh.open(zenoh_config(router))
    yield s
    s.close()


class ServiceProcess:
    """A service started as a child process against the test router."""

    def __init__(self, router: str, module: str, name: str, *args: str, root: str = "mimic", env: dict | None = None):
        self.name, self.root, self.router = name, root, router
        self.instance = f"test-{os.getpid()}-{free_port()}"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", module, "--router", router, "--root", root, "--instance", self.instance, *args],
            cwd=ROOT,
            env=child_env({**os.environ, **(env or {})}),  # a killed test run leaves no service behind
        )

    def wait_alive(self, session: zenoh.Session, timeout_s: float = 30.0) -> None:
        key = f"{self.root}/service/{self.name}/{self.instance}"
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.name} exited with {self.proc.returncode}")
            if any(r.ok for r in session.liveliness().get(key, timeout=0.5)):
                return
            time.sleep(0.1)
        raise TimeoutError(f"{self.name} declared no liveliness token {key} in {timeout_s} s")

    def health(self, session: zenoh.Session) -> dict:
        return query_json(session, f"{self.root}/service/{self.name}/health")

    def stop(self) -> int:
        self.proc.terminate()
        try:
            return self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait(5)


def query_json(session: zenoh.Session, selector: str, body: dict | None = None, timeout: float = 10.0) -> dict:
    """One JSON reply to a query (raises if none)."""
    payload = None if body is None else json.dumps(body).encode()
    for reply in session.get(selector, payload=payload, timeout=timeout):
        if reply.ok:
            return json.loads(reply.ok.payload.to_bytes())
    raise TimeoutError(f"no reply to {selector}")


@pytest.fixture
def start_service(router: str, session: zenoh.Session):
    """Start a service module as a process; it is stopped after the test."""
    started: list[ServiceProcess] = []

    def start(module: str, name: str, *args: str, **kwargs) -> ServiceProcess:
        svc = ServiceProcess(router, module, name, *args, **kwargs)
        started.append(svc)
        svc.wait_alive(session)
        return svc

    yield start
    for svc in started:
        svc.stop()


class Collector:
    """Subscribe to a key and keep every sample's payload."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.samples: list[tuple[str, bytes, str]] = []
        self._sub = session.declare_subscriber(key, lambda s: self.samples.append((str(s.key_expr), s.payload.to_bytes(), str(s.encoding))))

    def wait_for(self, n: int, timeout_s: float = 10.0) -> list[tuple[str, bytes, str]]:
        deadline = time.monotonic() + timeout_s
        while len(self.samples) < n and time.monotonic() < deadline:
            time.sleep(0.02)
        return list(self.samples)

    def close(self) -> None:
        self._sub.undeclare()


@pytest.fixture
def collect(session: zenoh.Session):
    made: list[Collector] = []

    def make(key: str) -> Collector:
        c = Collector(session, key)
        made.append(c)
        return c

    yield make
    for c in made:
        c.close()
