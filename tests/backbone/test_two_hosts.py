"""Two hosts, one router each, the control router connected to the training router (compose.yaml's
layout, here as local processes): topics, liveliness tokens and queries cross between them."""

from __future__ import annotations

import subprocess
import sys
import time

import zenoh

from conftest import ROOT, ServiceProcess, free_port, query_json
from shared import codec
from shared.bus import zenoh_config
from shared.lifeline import child_env
from shared.messages import SkeletonFrame
from shared.router import wait_for_endpoint


def _router(listen: str, *connect: str) -> subprocess.Popen:
    args = [a for c in connect for a in ("--connect", c)]
    proc = subprocess.Popen([sys.executable, "-m", "shared.router", "--listen", listen, *args], cwd=ROOT, env=child_env())
    wait_for_endpoint(listen, 15)
    return proc


def test_a_service_on_the_control_router_is_seen_probed_and_heard_from_the_training_router():
    training_ep, control_ep = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    training = _router(training_ep)
    control = _router(control_ep, training_ep)  # as router-control --connect router-training
    on_control = zenoh.open(zenoh_config(control_ep))
    on_training = zenoh.open(zenoh_config(training_ep))
    svc = ServiceProcess(control_ep, "services.capture_replay", "capture-replay")
    frames: list[bytes] = []
    try:
        svc.wait_alive(on_control)
        sub = on_training.declare_subscriber("mimic/capture/skeleton", lambda s: frames.append(s.payload.to_bytes()))
        deadline = time.monotonic() + 10  # the routers exchange declarations after their link is up
        while time.monotonic() < deadline and not any(
                r.ok for r in on_training.liveliness().get(f"mimic/service/capture-replay/{svc.instance}", timeout=1.0)):
            time.sleep(0.2)
        assert time.monotonic() < deadline, "the training host does not see the control host's service"
        health = query_json(on_training, "mimic/service/capture-replay/health")
        assert health["status"] == "ok"
        reply = query_json(on_training, "mimic/service/capture-replay/replay", {"path": "deepmimic:walk", "timing": {"speed": 5}})
        assert reply["ok"]
        deadline = time.monotonic() + 10
        while len(frames) < 20 and time.monotonic() < deadline:
            time.sleep(0.05)
        got = [codec.decode(p, SkeletonFrame) for p in frames]
        assert len(got) >= 20 and [m.frame_index for m in got[:20]] == list(range(20))
        sub.undeclare()
    finally:
        svc.stop()
        for s in (on_control, on_training):
            s.close()
        for r in (control, training):
            r.terminate()
            r.wait(10)
