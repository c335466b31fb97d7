"""The command gate: limits and rate limits are enforced, garbage is rejected and counted, the watchdog holds."""

from __future__ import annotations

import numpy as np
import pytest

from services.simulation.physics import Simulator
from services.simulation.safety import CommandGate

NAMES = ("a", "b")


def gate(**kwargs) -> CommandGate:
    g = CommandGate(NAMES, np.array([-1.0, 0.0]), np.array([1.0, 2.0]), np.array([2.0, 4.0]), **kwargs)
    g.reset(np.array([0.0, 1.0]), now_s=0.0)
    return g


@pytest.fixture(scope="module")
def nao() -> Simulator:
    return Simulator("nao")


@pytest.fixture(scope="module")
def jaco() -> Simulator:
    return Simulator("jaco2")


@pytest.mark.parametrize(
    "names, positions, velocities, words",
    [
        (("a", "b"), (np.nan, 0.5), None, "non-finite positions"),
        (("a",), (np.inf,), None, "non-finite positions"),
        (("a",), (0.1,), (-np.inf,), "non-finite velocities"),
        (("a", "elbow"), (0.1, 0.2), None, "unknown joint"),
        (("a", "a"), (0.1, 0.2), None, "repeat"),
        (("a", "b"), (0.1,), None, "2 names but 1 positions"),
        ((), (), None, "no joints"),
        (("a",), ("x",), None, "not numbers"),
    ],
)
def test_garbage_is_rejected_whole_with_a_reason_and_counted(names, positions, velocities, words) -> None:
    """A command with NaN/inf, unknown or repeated names or mismatched lengths is rejected with a
    reason, counted, and changes nothing."""
    g = gate()
    before = g.target
    verdict = g.submit(names, positions, velocities, now_s=0.01)
    assert not verdict.accepted and words in verdict.reason
    assert g.counters.rejected == 1 and g.counters.accepted == 0
    assert np.array_equal(g.target, before)


def test_unknown_name_reason_lists_the_valid_joints() -> None:
    """The rejection of an unknown joint names every joint that could have been meant."""
    verdict = gate(aliases={"c": "a"}).submit(("LElbow",), (0.0,), now_s=0.0)
    assert "a, b, c" in verdict.reason


def test_positions_and_velocities_are_clamped_to_the_limits() -> None:
    """Targets beyond the limits become the limits, velocities beyond vmax become ±vmax, and the
    clamped joints are reported."""
    g = gate()
    verdict = g.submit(NAMES, (5.0, -3.0), (0.0, -100.0), now_s=0.0)
    assert verdict.accepted and set(verdict.clamped) == {"a", "b"}
    assert np.array_equal(g.target, [1.0, 0.0])
    assert g.counters.clamped == 1


def test_setpoint_ramps_at_most_vmax_and_amax_and_lands_on_the_target() -> None:
    """A position jump becomes a trapezoidal ramp: each step's setpoint change is at most vmax·dt,
    its speed changes by at most amax·dt, and it stops exactly on the target after
    distance / vmax + vmax / amax."""
    g = gate(accel_time_s=0.1)
    dt, previous, rate, t = 0.002, g.setpoint.copy(), np.zeros(2), 0.0
    for _ in range(1000):
        g.submit(("a",), (1.0,), now_s=t)  # streamed, as a controller does (silence trips the watchdog)
        current = g.advance(t, dt).copy()
        assert np.all(np.abs(current - previous) <= g.vmax * dt + 1e-12)
        t += dt
        if current[0] == 1.0:
            break
        assert np.all(np.abs((current - previous) / dt - rate) <= g.amax * dt + 1e-9)
        rate, previous = (current - previous) / dt, current
    assert current[0] == 1.0 and current[1] == 1.0
    assert 1.0 / 2.0 <= t == pytest.approx(1.0 / 2.0 + 0.1, abs=0.02)
    for _ in range(10):  # and stays there
        assert g.advance(t, dt)[0] == 1.0


def test_velocity_is_a_first_order_hold_until_the_watchdog() -> None:
    """With a velocity the target moves on at that velocity (the setpoint trailing it by the
    braking distance v²/(2·amax)); after 100 ms of silence it stops."""
    g = gate()
    g.submit(("b",), (1.0,), (1.0,), now_s=0.0)
    t, dt = 0.0, 0.002
    while t < 0.05 - 1e-9:
        g.advance(t, dt)
        t += dt
    assert g.setpoint[1] == pytest.approx(1.05 - 1.0 / (2 * g.amax[1]), abs=0.003)
    while t < 0.5:
        g.advance(t, dt)
        t += dt
    assert g.holding
    assert 1.08 < g.setpoint[1] < 1.12  # moved on for 100 ms only, then stopped


def test_alias_drives_its_leader_and_the_leader_wins() -> None:
    """NAO-style alias: naming only the follower moves the leader; naming both, the leader's value is used."""
    g = gate(aliases={"c": "a"})
    g.submit(("c",), (0.5,), now_s=0.0)
    assert g.target[0] == 0.5
    g.submit(("c", "a"), (0.9, -0.3), now_s=0.0)
    assert g.target[0] == -0.3


def test_nao_commands_beyond_limits_keep_the_state_within_limits(nao: Simulator) -> None:
    """Arm and head commands far beyond every limit leave setpoints at the limits and the measured
    joints within the limits up to 0.06 rad (the model's soft joint-limit constraint, MuJoCo's
    default solref, gives that much under gravity and a servo at full torque)."""
    nao.reset()
    joints = [j for j in nao.spec.commanded if j.startswith(("Head", "L", "R")) and "Hip" not in j
              and "Knee" not in j and "Ankle" not in j]
    index = [nao.spec.commanded.index(j) for j in joints]
    for sign in (1.0, -1.0):
        for _ in range(150):
            verdict = nao.command(joints, [sign * 10.0] * len(joints))
            assert verdict.accepted and set(verdict.clamped) == set(joints)
            nao.step(0.01)
            snap = nao.snapshot()
            setpoints = np.array([snap.setpoints[snap.names.index(j)] for j in joints])
            measured = np.array([snap.positions[snap.names.index(j)] for j in joints])
            lo, hi = nao.spec.lower[index], nao.spec.upper[index]
            assert np.all((setpoints >= lo) & (setpoints <= hi))
            assert np.all((measured >= lo - 0.06) & (measured <= hi + 0.06))
        assert np.allclose(setpoints, hi if sign > 0 else lo)


def test_nao_huge_jump_is_rate_limited_to_vmax(nao: Simulator) -> None:
    """HeadYaw commanded from 0 to 2 rad at once turns no faster than its 8.27 rad/s and takes at
    least 2 / vmax to get there."""
    nao.reset()
    vmax = nao.spec.vmax[nao.spec.commanded.index("HeadYaw")]
    nao.command(("HeadYaw",), (2.0,))
    k = nao.spec.joints.index("HeadYaw")
    speeds, arrived = [], None
    for _ in range(300):
        nao.command(("HeadYaw",), (2.0,))
        nao.step(nao.timestep_s)
        snap = nao.snapshot()
        speeds.append(abs(snap.velocities[k]))
        if arrived is None and snap.positions[k] > 1.99:
            arrived = snap.sim_time_s
    assert max(speeds) <= 1.05 * vmax
    assert arrived is not None and arrived >= 2.0 / vmax


def test_watchdog_holds_the_nao_pose_after_100_ms_of_silence(nao: Simulator) -> None:
    """After commands stop, the NAO holds its pose from 100 ms on: the head brakes short of the
    turn it was ramping to, and over the next 2 s the setpoints stay put, the robot neither
    collapses nor drifts."""
    nao.reset()
    k = nao.spec.joints.index("HeadYaw")
    for _ in range(30):
        nao.command(nao.spec.commanded, nao.spec.home)
        nao.step(0.01)
    targets = dict(zip(nao.spec.commanded, nao.spec.home))
    targets["HeadYaw"] = 2.0
    nao.command(list(targets), list(targets.values()))  # last command: a head turn, then silence
    trips = nao.gate.counters.watchdog_trips
    nao.step(0.09)
    assert not nao.snapshot().holding
    nao.step(0.02)
    assert nao.snapshot().holding and nao.gate.counters.watchdog_trips == trips + 1
    nao.step(0.5)
    held = nao.snapshot()
    assert 0.4 < held.setpoints[k] < 1.3  # ramped ~0.1 s, braked at amax, far from 2.0
    nao.step(2.0)
    end = nao.snapshot()
    assert end.holding and not end.fallen
    assert np.array_equal(end.setpoints, held.setpoints)
    assert np.max(np.abs(end.positions - held.positions)) < 0.02
    assert np.linalg.norm(end.base_position - held.base_position) < 0.005


def test_jaco2_commands_beyond_limits_are_clamped(jaco: Simulator) -> None:
    """Joint 2 commanded to 0 (below its 47° stop) and joint 3 to 400° (above its 341° stop) get
    setpoints at the stops, and the measured joints never pass them."""
    jaco.reset()
    for _ in range(900):
        verdict = jaco.command(("joint_2", "joint_3"), (0.0, np.deg2rad(400.0)))
        assert set(verdict.clamped) == {"joint_2", "joint_3"}
        jaco.step(0.01)
        snap = jaco.snapshot()
        assert snap.positions[1] >= np.deg2rad(47.0) - 0.01
        assert snap.positions[2] <= np.deg2rad(341.0) + 0.01
    assert snap.setpoints[1] == pytest.approx(np.deg2rad(47.0), abs=1e-6)
    assert snap.setpoints[2] == pytest.approx(np.deg2rad(341.0), abs=1e-6)
