"""The trajectory-planning service tests' fixtures, one set per test module that imports them: an
`IdealArm` at the module's START pose and the service, under the module's ROOT_KEY (so two
modules' services never hear each other), on the module's ``bus`` session (tests/conftest.py)."""

from __future__ import annotations

import pytest
from conftest import ServiceProcess
from ideal_arm import IdealArm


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
