"""The trajectory-planning service tests' fixtures, one set per test module that imports them: a
bus session, an `IdealArm` at the module's START pose and the service, under the module's
ROOT_KEY (so two modules' services never hear each other)."""

from __future__ import annotations

import pytest
import zenoh
from conftest import ServiceProcess
from ideal_arm import IdealArm

from shared.bus import zenoh_config


@pytest.fixture(scope="module")
def bus(router):
    s = zenoh.open(zenoh_config(router))
    yield s
    s.close()


@pytest.fixture(scope="module")
def arm(bus, request):
    a = IdealArm(bus, request.module.ROOT_KEY, request.module.START)
    yield a
    a.close()


@pytest.fixture(scope="module")
def planning(router, bus, arm, request):
    svc = ServiceProcess(router, "services.trajectory_planning", "trajectory-planning", root=request.module.ROOT_KEY)
    try:
        svc.wait_alive(bus, 60.0)
        yield svc
    finally:
        svc.stop()
