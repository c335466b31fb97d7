"""capture-replay contract: it replays files onto the bus at their rate, reports status, rejects bad requests."""

from __future__ import annotations

import time

import numpy as np
import pytest

from conftest import query_json
from services.capture_replay.readers import write_ntu_skeleton
from shared import codec
from shared.keys import Keys
from shared.messages import FootContacts, ReplayStatus, SkeletonFrame
from shared.skeleton import SkeletonSequence

SERVICE = ("services.capture_replay", "capture-replay")


def _ntu(tmp_path, n=30):
    t = np.arange(n) / 30.0
    base = np.tile([0.0, 0.0, 2.5], (25, 1))
    pos = base[None] + 0.1 * np.sin(t)[:, None, None] * np.arange(25)[None, :, None] / 25
    seq = SkeletonSequence.from_positions(pos, 30.0, source="synthetic")
    path = tmp_path / "S001C001P001R001A001.skeleton"
    write_ntu_skeleton(seq, path)
    return path, pos


def _status(samples):
    return [codec.decode(p, ReplayStatus) for _, p, _ in samples]


def test_a_replayed_ntu_file_arrives_frame_by_frame_at_its_rate(tmp_path, session, start_service, collect):
    path, pos = _ntu(tmp_path)
    svc = start_service(*SERVICE)
    frames, status = collect("mimic/capture/skeleton"), collect("mimic/capture/status")
    time.sleep(0.3)
    reply = query_json(session, "mimic/service/capture-replay/replay", {"path": str(path)})
    assert reply["ok"] and reply["result"]["frames"] == 30
    assert reply["result"]["body_id"] == SkeletonSequence.from_positions(pos, 30.0).body_id  # the body it chose says so
    got = frames.wait_for(30, 10)
    msgs = [codec.decode(p, SkeletonFrame) for _, p, _ in got]
    assert [m.frame_index for m in msgs] == list(range(30))
    np.testing.assert_allclose(msgs[7].positions(), pos[7], atol=1e-6)
    span = msgs[-1].header.origin_stamp_s - msgs[0].header.origin_stamp_s
    assert 29 / 30 * 0.8 < span < 29 / 30 * 1.5
    deadline = time.monotonic() + 5
    while "finished" not in [s.state for s in _status(status.samples)] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert [s.state for s in _status(status.samples)][0] == "started"
    assert _status(status.samples)[-1].state == "finished"
    assert svc.health(session)["messages_out"]["mimic/capture/skeleton"] == 30


def test_speed_window_and_noise_options_are_honoured(tmp_path, session, start_service, collect):
    path, pos = _ntu(tmp_path)
    start_service(*SERVICE)
    frames = collect("mimic/capture/skeleton")
    time.sleep(0.3)
    body = {"path": str(path), "timing": {"speed": 4.0, "start_s": 0.5}, "noise": {"jitter_m": 0.01, "leap_rate": 0.0}, "seed": 3}
    assert query_json(session, "mimic/service/capture-replay/replay", body)["ok"]
    got = [codec.decode(p, SkeletonFrame) for _, p, _ in frames.wait_for(15, 10)]
    assert got[0].frame_index == 15 and len(got) == 15
    span = got[-1].header.origin_stamp_s - got[0].header.origin_stamp_s
    assert span < 14 / 30 / 4 * 2
    err = np.std([m.positions() - pos[m.frame_index] for m in got])
    assert 0.005 < err < 0.02


def test_deepmimic_clip_replay_publishes_foot_contacts(session, start_service, collect):
    start_service(*SERVICE)
    contacts = collect("mimic/capture/contacts")
    time.sleep(0.3)
    reply = query_json(session, "mimic/service/capture-replay/replay", {"path": "deepmimic:walk", "timing": {"speed": 5}})
    assert reply["ok"] and reply["result"]["body_id"] is None  # one subject: no body to choose
    got = [codec.decode(p, FootContacts) for _, p, _ in contacts.wait_for(20, 10)]
    assert len(got) >= 20 and any(c.left for c in got) and any(c.right for c in got)


def test_bad_requests_get_a_reason_are_counted_and_the_service_keeps_running(tmp_path, session, start_service):
    svc = start_service(*SERVICE)
    missing = query_json(session, "mimic/service/capture-replay/replay", {"path": str(tmp_path / "nope.skeleton")})
    assert not missing["ok"] and "no such file" in missing["error"]
    broken = tmp_path / "broken.skeleton"
    broken.write_text("3\n1\nnot numbers here\n")
    bad = query_json(session, "mimic/service/capture-replay/replay", {"path": str(broken)})
    assert not bad["ok"] and "broken.skeleton" in bad["error"] and "line" in bad["error"]
    junk = query_json(session, "mimic/service/capture-replay/replay", {"speed": "fast"})
    assert not junk["ok"] and "invalid replay options" in junk["error"]
    assert "\n" not in junk["error"] and "pydantic.dev" not in junk["error"], junk["error"]  # one line, not pydantic's dump
    health = svc.health(session)
    assert health["rejected"]["mimic/service/capture-replay/replay"] == 3
    assert svc.proc.poll() is None


def test_startup_file_replays_and_exits_when_asked(tmp_path, router, session, collect):
    import subprocess, sys

    path, _ = _ntu(tmp_path, n=10)
    frames = collect("mimic/capture/skeleton")
    time.sleep(0.2)
    proc = subprocess.run([sys.executable, "-m", "services.capture_replay", "--router", router, "--file", str(path), "--exit-when-done"], timeout=60)
    assert proc.returncode == 0
    assert len(frames.wait_for(10, 3)) == 10


@pytest.mark.parametrize("restarted", [False, True], ids=["gone", "restarted"])
def test_mimic_replay_gives_up_when_capture_replay_dies_under_it(restarted, router, session, start_service):
    """Killed, or killed and started again as `mimic up` restarts a child: the new instance knows
    nothing of the replay, so the replay is as lost (before, its token kept the CLI waiting forever)."""
    import signal
    import subprocess
    import sys

    from conftest import ROOT

    svc = start_service(*SERVICE)
    cli = subprocess.Popen([sys.executable, "-m", "shared.cli", "replay", "deepmimic:walk", "--loop", "--router", router],
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert cli.stdout.readline().startswith("replaying deepmimic:walk"), "the replay did not start"
        time.sleep(1.5)
        svc.proc.send_signal(signal.SIGKILL)
        started = time.monotonic()
        if restarted:
            start_service(*SERVICE)
        assert cli.wait(30) == 1
        out = cli.stdout.read()
        assert "capture-replay is gone" in out, out
        assert time.monotonic() - started < 15  # the 5 s silence, a liveliness check, no more
    finally:
        if cli.poll() is None:
            cli.kill()
