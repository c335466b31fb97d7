"""simulation-nao and simulation-jaco2 on the bus: state at 100 Hz, commands move the robot within its
limits, garbage is rejected and counted, the watchdog holds, reset, lockstep determinism, render, log."""

from __future__ import annotations

import ctypes.util
import time
from collections.abc import Iterator
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
import zenoh
from conftest import Collector, ServiceProcess, query_json

from services.simulation.robot import JACO2_LINK_BODIES, NAO_LINK_BODIES, robot_spec
from services.simulation.support import signed_distance_inside
from shared import codec
from shared.messages import JointCommand, RobotState
from shared.recording import read_messages
from shared.robots.jaco2 import JACO2_JOINTS
from shared.robots.nao import NAO_JOINTS

ROBOTS = ("nao", "jaco2")
SPECS = {robot: robot_spec(robot) for robot in ROBOTS}
# One joint per robot to move: the NAO's head (its legs keep it standing), the Jaco2's shoulder.
MOVE = {"nao": ("HeadYaw", 0.6), "jaco2": ("joint_1", 0.25)}
needs_osmesa = pytest.mark.skipif(
    ctypes.util.find_library("OSMesa") is None,
    reason="libOSMesa not found: `apt-get install -y libosmesa6` (scripts/test does); the render request needs it",
)


def _start(router: str, bus: zenoh.Session, robot: str, *args: str, root: str = "mimic") -> ServiceProcess:
    svc = ServiceProcess(router, "services.simulation", f"simulation-{robot}", "--robot", robot, *args, root=root)
    try:
        svc.wait_alive(bus)
        # The liveliness token comes with the node, before the ports and requests are declared;
        # status "ok" (node.ready()) comes after them.
        deadline = time.monotonic() + 30
        while svc.health(bus)["status"] != "ok":
            if time.monotonic() > deadline:
                raise TimeoutError(f"{svc.name} did not report ok in 30 s")
            time.sleep(0.05)
    except BaseException:
        svc.stop()
        raise
    return svc


@pytest.fixture(scope="module")
def realtime(router: str, bus: zenoh.Session) -> Iterator[dict[str, ServiceProcess]]:
    """Both instances in realtime pacing (the default), for the whole module."""
    started: dict[str, ServiceProcess] = {}
    try:
        for robot in ROBOTS:
            started[robot] = _start(router, bus, robot)
        yield started
    finally:
        for svc in started.values():
            svc.stop()


@pytest.fixture(scope="module")
def lockstep(router: str, bus: zenoh.Session) -> Iterator[dict[str, ServiceProcess]]:
    """Both instances in lockstep pacing, under their own root so their states do not mix with realtime's."""
    started: dict[str, ServiceProcess] = {}
    try:
        for robot in ROBOTS:
            started[robot] = _start(router, bus, robot, "--pacing", "lockstep", root="lock")
        yield started
    finally:
        for svc in started.values():
            svc.stop()


def command(robot: str, names, positions, velocities=None, origin: float | None = None) -> bytes:
    return codec.encode(JointCommand.build(origin_stamp_s=origin, robot=robot, names=tuple(names),
                                           positions=tuple(map(float, positions)),
                                           velocities=None if velocities is None else tuple(map(float, velocities))))


def states(collector: Collector) -> list[RobotState]:
    return [codec.decode(payload, RobotState) for _, payload, _ in list(collector.samples)]


def request(bus: zenoh.Session, svc: ServiceProcess, verb: str, body: dict | None = None) -> dict:
    return query_json(bus, f"{svc.root}/service/{svc.name}/{verb}", body if body is not None else {}, timeout=30)


def reset(bus: zenoh.Session, svc: ServiceProcess, **body) -> RobotState:
    reply = request(bus, svc, "reset", body)
    assert reply["ok"], reply
    return RobotState.model_validate(reply["result"]["state"])


def stream(pub, payload_of, seconds: float, hz: float = 100.0) -> None:
    """Put ``payload_of(i)`` at ``hz`` for ``seconds`` of wall time."""
    period, start = 1.0 / hz, time.monotonic()
    for i in range(int(round(seconds * hz))):
        pub.put(payload_of(i))
        time.sleep(max(0.0, start + (i + 1) * period - time.monotonic()))


def step(bus, svc, duration_s: float, names=None, positions=None, velocities=None, origin=None) -> dict:
    body: dict = {"duration_s": duration_s}
    if names is not None:
        body["command"] = {"names": list(names), "positions": list(map(float, positions)),
                           "velocities": None if velocities is None else list(map(float, velocities)),
                           "origin_stamp_s": origin}
    return request(bus, svc, "step", body)


def stepped_state(reply: dict) -> RobotState:
    assert reply["ok"], reply
    return RobotState.model_validate(reply["result"]["state"])


# -- realtime ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("robot", ROBOTS)
def test_state_is_published_at_about_100_hz_with_joints_links_com_and_contacts(robot, realtime, bus):
    """Each instance publishes RobotState on mimic/<robot>/state at >= 50 Hz (100 Hz nominal) with its
    vendor joints and evaluation links; the standing NAO has both feet in contact, a support polygon
    that contains its CoM, and has not fallen; the Jaco2 has no floating base."""
    reset(bus, realtime[robot])
    time.sleep(0.2)
    c = Collector(bus, f"mimic/{robot}/state")
    time.sleep(1.0)
    got = states(c)
    c.close()
    assert len(got) >= 50, f"{len(got)} states in 1 s"
    assert all(s.robot == robot for s in got)
    sim_times = [s.sim_time_s for s in got]
    assert np.all(np.diff(sim_times) > 0) and np.allclose(np.diff(sim_times), 0.01, atol=1e-6)
    last = got[-1]
    assert last.names == (NAO_JOINTS if robot == "nao" else JACO2_JOINTS)
    assert set(last.links) == set(NAO_LINK_BODIES if robot == "nao" else JACO2_LINK_BODIES)
    assert not last.fallen
    if robot == "nao":
        assert last.base is not None and 0.28 < last.base.position[2] < 0.36
        assert last.contact_left and last.contact_right
        assert signed_distance_inside(last.polygon(), np.asarray(last.com_world)) > 0.02
    else:
        assert last.base is None and len(last.support_polygon_world) == 0


@pytest.mark.parametrize("robot", ROBOTS)
def test_streamed_commands_move_the_robot_and_states_carry_the_commands_origin(robot, realtime, bus):
    """A joint target streamed at 100 Hz is reached (within 0.02 rad), the other joints keep their
    pose, and the states published after it carry the command's origin stamp."""
    svc = realtime[robot]
    start = reset(bus, svc)
    joint, delta = MOVE[robot]
    k = start.names.index(joint)
    target = start.positions[k] + delta
    origin = time.time() - 1.0  # a capture frame one second ago
    pub = bus.declare_publisher(f"mimic/{robot}/command")
    c = Collector(bus, f"mimic/{robot}/state")
    stream(pub, lambda i: command(robot, (joint,), (target,), origin=origin), 0.8 if robot == "nao" else 1.0)
    time.sleep(0.05)
    got = states(c)
    c.close()
    pub.undeclare()
    end = got[-1]
    assert end.positions[k] == pytest.approx(target, abs=0.02)
    others = [i for i, n in enumerate(end.names) if n != joint and n not in ("LHand", "RHand")]
    assert np.max(np.abs(np.asarray(end.positions)[others] - np.asarray(start.positions)[others])) < 0.05
    assert any(s.header.origin_stamp_s == origin for s in got) and end.header.origin_stamp_s == origin
    assert all(s.header.origin_stamp_s in (origin, s.header.stamp_s) for s in got)


@pytest.mark.parametrize("robot", ROBOTS)
def test_garbage_wrong_schema_nan_unknown_joints_and_wrong_robot_are_rejected_and_counted(robot, realtime, bus):
    """Five bad commands — bytes that are no message, a RobotState, a NaN position, an unknown joint,
    a command for the other robot — are rejected with reasons and counted; the instance keeps
    publishing and the next valid command still moves the robot."""
    svc = realtime[robot]
    start = reset(bus, svc)
    before = svc.health(bus)["rejected"].get(f"mimic/{robot}/command", 0)
    key = f"mimic/{robot}/command"
    pub = bus.declare_publisher(key)
    joint, delta = MOVE[robot]
    good = command(robot, (joint,), (start.positions[start.names.index(joint)] + delta,))
    raw = JointCommand.build(robot=robot, names=(joint,), positions=(0.0,)).model_dump(mode="python")
    raw["positions"] = (float("nan"),)
    unknown = {**JointCommand.build(robot=robot, names=(joint,), positions=(0.0,)).model_dump(mode="python"), "names": ("Elbow",)}
    other = "jaco2" if robot == "nao" else "nao"
    other_joint = MOVE[other][0]
    bad = [
        b"\x00garbage",
        codec.encode(RobotState.build(robot=robot, sim_time_s=0.0, names=(joint,), positions=(0.0,), velocities=(0.0,))),
        codec.msgpack.packb(codec._pack_floats(raw)),
        codec.msgpack.packb(codec._pack_floats(unknown)),
        command(other, (other_joint,), (0.0,)),
    ]
    for payload in bad:
        pub.put(payload)
        time.sleep(0.03)
    time.sleep(0.2)
    health = svc.health(bus)
    assert health["rejected"][key] - before == 5, health
    reasons = " | ".join(health["last_rejections"][-5:])
    assert "finite" in reasons and "Elbow" in reasons and f"robot {other!r}" in reasons, reasons
    assert svc.proc.poll() is None and health["status"] == "ok"
    c = Collector(bus, f"mimic/{robot}/state")
    stream(pub, lambda i: good, 0.6)
    time.sleep(0.05)
    got = states(c)
    c.close()
    pub.undeclare()
    assert len(got) >= 30
    k = start.names.index(joint)
    assert abs(got[-1].positions[k] - start.positions[k]) > 0.5 * delta


@pytest.mark.parametrize("robot", ROBOTS)
def test_the_watchdog_stops_a_velocity_command_100_ms_after_commands_stop(robot, realtime, bus):
    """One command with a velocity, then silence: the joint moves on for about 100 ms (plus braking),
    not on to its limit, and the instance reports that it holds the pose, which stays put."""
    svc = realtime[robot]
    start = reset(bus, svc)
    joint = MOVE[robot][0]
    k = start.names.index(joint)
    trips = svc.health(bus)["detail"]["commands"]["watchdog_trips"]
    speed = 1.0 if robot == "nao" else 0.5  # [rad/s], below vmax
    pub = bus.declare_publisher(f"mimic/{robot}/command")
    pub.put(command(robot, (joint,), (start.positions[k],), (speed,)))
    pub.undeclare()
    time.sleep(0.8)
    health = svc.health(bus)["detail"]
    c = Collector(bus, f"mimic/{robot}/state")
    time.sleep(0.5)
    held = states(c)
    c.close()
    assert health["holding"] and health["commands"]["watchdog_trips"] == trips + 1
    moved = held[-1].positions[k] - start.positions[k]
    assert 0.5 * speed * 0.1 < moved < 0.02 + speed * 0.15, moved  # ~ speed * 100 ms (+ braking, servo lag)
    positions = np.array([s.positions for s in held])
    assert np.max(np.ptp(positions[:, [k]], axis=0)) < 0.005


def test_reset_restores_the_start_pose_and_an_unknown_keyframe_is_refused_with_the_valid_ones(realtime, bus):
    """After a move, reset puts the NAO back on its stand keyframe; reset to a keyframe the scene
    lacks is refused naming 'stand', counted as rejected, and changes nothing."""
    svc = realtime["nao"]
    start = reset(bus, svc)
    pub = bus.declare_publisher("mimic/nao/command")
    stream(pub, lambda i: command("nao", ("HeadYaw",), (0.8,)), 0.4)
    pub.undeclare()
    again = reset(bus, svc, keyframe="stand")
    assert np.allclose(again.positions, start.positions, atol=1e-9)
    assert again.sim_time_s == 0.0
    reply = request(bus, svc, "reset", {"keyframe": "handstand"})
    assert not reply["ok"] and "stand" in reply["error"] and "handstand" in reply["error"]
    assert svc.health(bus)["rejected"]["mimic/service/simulation-nao/reset"] >= 1
    reply = request(bus, svc, "reset", {"keyframe": 3})
    assert not reply["ok"] and "keyframe" in reply["error"]


def test_step_is_refused_outside_lockstep_pacing(realtime, bus):
    """A step request to a realtime instance is refused and says which pacing it needs."""
    reply = request(bus, realtime["jaco2"], "step", {"duration_s": 0.1})
    assert not reply["ok"] and "lockstep" in reply["error"]


# -- lockstep ---------------------------------------------------------------------------------------
def scripted_run(bus, svc, robot: str) -> list[RobotState]:
    """Reset, then 30 steps of 20 ms, each with a command: a slow wave of the MOVE joint."""
    reset(bus, svc)
    joint, delta = MOVE[robot]
    spec = SPECS[robot]
    home = spec.home[spec.commanded.index(joint)]
    return [stepped_state(step(bus, svc, 0.02, (joint,), (home + delta * np.sin(i / 5.0),))) for i in range(30)]


@pytest.mark.parametrize("robot", ROBOTS)
def test_lockstep_runs_with_the_same_commands_give_identical_states(robot, lockstep, bus):
    """Two lockstep runs of the same step requests (command and duration) produce bit-identical
    states, and each step advances simulation time by exactly its duration."""
    svc = lockstep[robot]
    first, second = scripted_run(bus, svc, robot), scripted_run(bus, svc, robot)
    assert [s.sim_time_s for s in first] == pytest.approx([0.02 * (i + 1) for i in range(30)], abs=1e-9)
    for a, b in zip(first, second):
        assert a.positions == b.positions and a.velocities == b.velocities and a.com_world == b.com_world
        assert a.links == b.links and a.support_polygon_world == b.support_polygon_world
    k = first[0].names.index(MOVE[robot][0])
    assert np.ptp([s.positions[k] for s in first]) > 0.05  # the wave did move the joint


def test_lockstep_publishes_one_state_per_period_and_refuses_fractional_steps(lockstep, bus):
    """A 0.25 s step publishes 25 states 10 ms apart, ending where the reply says; a 15 ms step
    (not a whole number of 10 ms periods) and a NaN command are refused and nothing moves."""
    svc = lockstep["nao"]
    reset(bus, svc)
    c = Collector(bus, "lock/nao/state")
    time.sleep(0.2)
    end = stepped_state(step(bus, svc, 0.25))
    time.sleep(0.3)
    got = states(c)
    c.close()
    assert len(got) == 25 and got[-1].sim_time_s == pytest.approx(end.sim_time_s) == pytest.approx(0.25)
    assert np.allclose(np.diff([s.sim_time_s for s in got]), 0.01, atol=1e-9)
    reply = step(bus, svc, 0.015)
    assert not reply["ok"] and "whole number" in reply["error"]
    reply = request(bus, svc, "step", {"duration_s": 0.01, "command": {"names": ["HeadYaw"], "positions": [float("nan")]}})
    assert not reply["ok"] and "finite" in reply["error"]
    rejected = svc.health(bus)["rejected"].get("lock/service/simulation-nao/step", 0)
    reply = step(bus, svc, 0.01, ("HeadYaw", "Elbow"), (0.1, 0.2))
    assert not reply["ok"] and "unknown joint" in reply["error"]
    assert svc.health(bus)["rejected"]["lock/service/simulation-nao/step"] == rejected + 1
    after = stepped_state(step(bus, svc, 0.01))
    assert after.sim_time_s == pytest.approx(0.26)


@pytest.mark.parametrize("robot, joint, target", [
    ("nao", "HeadYaw", 10.0),           # limit 2.0857 rad
    ("jaco2", "joint_3", 0.0),          # limit 19 deg = 0.3316 rad
])
def test_commands_beyond_the_limit_end_at_the_limit_and_no_joint_outruns_its_speed_limit(robot, joint, target, lockstep, bus):
    """A position far past the joint limit, with a velocity far past vmax, streamed every 50 ms:
    the joint ends at the limit (within MuJoCo's soft-limit slack) and never moves faster than
    vmax; the instance counts the clamped commands."""
    svc = lockstep[robot]
    spec = SPECS[robot]
    i = spec.commanded.index(joint)
    limit = spec.upper[i] if target > spec.home[i] else spec.lower[i]
    clamped = svc.health(bus)["detail"]["commands"]["clamped_messages"]
    reset(bus, svc)
    c = Collector(bus, f"lock/{robot}/state")
    time.sleep(0.2)
    seconds = 0.6 if robot == "nao" else 1.6
    for _ in range(int(round(seconds / 0.05))):
        stepped_state(step(bus, svc, 0.05, (joint,), (target,), (1e3 * np.sign(target - spec.home[i]),)))
    time.sleep(0.3)
    got = states(c)
    c.close()
    k = got[0].names.index(joint)
    q = np.array([s.positions[k] for s in got])
    v = np.array([s.velocities[k] for s in got])
    slack = 0.06 if robot == "nao" else 0.01
    assert q[-1] == pytest.approx(limit, abs=slack)
    assert np.all(q <= spec.upper[i] + slack) and np.all(q >= spec.lower[i] - slack)
    assert np.max(np.abs(v)) <= 1.05 * spec.vmax[i]
    assert np.max(np.abs(v)) >= 0.8 * spec.vmax[i]  # it did go at full speed
    assert svc.health(bus)["detail"]["commands"]["clamped_messages"] - clamped == int(round(seconds / 0.05))


@needs_osmesa
def test_render_writes_the_next_seconds_as_mp4_and_png_frames(lockstep, bus, tmp_path: Path):
    """A render request for 0.4 s at 25 fps yields an MP4 of 10 frames of the requested size once
    0.4 s have been stepped, a reset in between included; PNG frames go to a folder; an unknown
    camera is refused naming the scene's cameras."""
    svc = lockstep["jaco2"]
    reset(bus, svc)
    video = tmp_path / "jaco2.mp4"
    reply = request(bus, svc, "render", {"path": str(video), "seconds": 0.4, "fps": 25, "width": 160, "height": 120})
    assert reply["ok"], reply
    assert reply["result"]["frames"] == 10 and reply["result"]["camera"] == "front"
    for i in range(2):
        stepped_state(step(bus, svc, 0.1, ("joint_1",), (4.8 + 0.1 * i,)))
    reset(bus, svc)  # the clock goes back: the video goes on
    for i in range(2):
        stepped_state(step(bus, svc, 0.1, ("joint_1",), (4.9 + 0.1 * i,)))
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        render = svc.health(bus)["detail"]["render"]
        if render and render["path"] == str(video) and render["done"]:
            break
        time.sleep(0.1)
    assert render["done"] and render["frames_written"] == 10 and not render["error"], render
    reader = imageio.get_reader(video, "ffmpeg")
    frames = [f for f in reader]
    reader.close()
    assert len(frames) == 10 and frames[0].shape == (120, 160, 3)
    assert np.unique(frames[0].reshape(-1, 3), axis=0).shape[0] > 10
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).max() > 0  # the arm moved

    folder = tmp_path / "frames"
    assert request(bus, svc, "render", {"path": str(folder), "seconds": 0.04, "fps": 25, "width": 64, "height": 48, "camera": "side"})["ok"]
    stepped_state(step(bus, svc, 0.1))
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and len(list(folder.glob("frame_*.png"))) < 1:
        time.sleep(0.1)
    time.sleep(0.5)
    assert sorted(p.name for p in folder.glob("*.png")) == ["frame_00000.png"]
    reply = request(bus, svc, "render", {"path": str(tmp_path / "x.mp4"), "seconds": 1, "camera": "nope"})
    assert not reply["ok"] and "front" in reply["error"] and "side" in reply["error"]


def test_state_log_holds_every_published_state_in_order(router, bus, tmp_path: Path):
    """With --log, every state the instance published is in the MCAP log, in sequence, readable
    with shared.recording after the instance stops."""
    path = tmp_path / "states.mcap"
    svc = _start(router, bus, "jaco2", "--pacing", "lockstep", "--log", str(path), root="logtest")
    try:
        reset(bus, svc)
        for _ in range(3):
            stepped_state(step(bus, svc, 0.1, ("joint_2",), (3.0,)))
        published = svc.health(bus)["messages_out"]["logtest/jaco2/state"]
    finally:
        assert svc.stop() == 0
    logged = list(read_messages(path))
    assert len(logged) == published == 31  # the reset's state and 3 x 10 periods
    assert {m.topic for m in logged} == {"jaco2/state"}
    assert [m.message.header.seq for m in logged] == list(range(31))
    assert logged[-1].message.sim_time_s == pytest.approx(0.3)
