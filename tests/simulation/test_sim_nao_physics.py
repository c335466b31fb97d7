"""Physics sanity of the simulated NAO: it stands, it falls when pushed over, its feet and CoM read right."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from services.simulation.physics import Simulator
from services.simulation.robot import FallCriterion
from services.simulation.support import convex_hull_ccw, polygon_area, signed_distance_inside
from shared.robots.nao import NaoKinematics

PERIOD_S = 0.01


@pytest.fixture(scope="module")
def sim() -> Simulator:
    return Simulator("nao")


def settled(sim: Simulator, seconds: float = 0.5):
    """Reset to the stand keyframe and let the contacts settle under stand-pose commands."""
    sim.reset()
    for _ in range(int(round(seconds / PERIOD_S))):
        sim.command(sim.spec.commanded, sim.spec.home)
        sim.step(PERIOD_S)
    return sim.snapshot()


def sole_corners_world(sim: Simulator) -> np.ndarray:
    """The 8 bottom corners of both sole boxes in world xy, from the geoms' pose and size."""
    corners = []
    for name in sim.spec.sole_geoms:
        g = sim.model.geom(name).id
        half = sim.model.geom_size[g]
        pos, rot = sim.data.geom_xpos[g], sim.data.geom_xmat[g].reshape(3, 3)
        for sx in (-1, 1):
            for sy in (-1, 1):
                corners.append(pos + rot @ (half * np.array([sx, sy, -1.0])))
    return np.array(corners)[:, :2]


def test_nao_stands_for_5_s_in_its_standing_pose(sim: Simulator) -> None:
    """With the stand pose commanded every 10 ms for 5 s the NAO never falls, sinks or slides."""
    start = settled(sim, 0.2)
    heights, drift = [], []
    for _ in range(500):
        sim.command(sim.spec.commanded, sim.spec.home)
        sim.step(PERIOD_S)
        snap = sim.snapshot()
        assert not snap.fallen
        heights.append(snap.base_position[2])
        drift.append(np.linalg.norm(snap.base_position[:2] - start.base_position[:2]))
    assert sim.time_s == pytest.approx(5.2, abs=1e-9)
    assert max(abs(h - start.base_position[2]) for h in heights) < 0.005
    assert max(drift) < 0.005
    assert snap.contact_left and snap.contact_right


def test_nao_falls_when_pushed_past_its_support_polygon(sim: Simulator) -> None:
    """A 20 N forward push for 0.3 s carries the CoM past the standing support polygon and the NAO
    falls; a 5 N push keeps the CoM inside and it stays up."""
    outcomes = {}
    for force in (5.0, 20.0):
        standing = settled(sim)
        polygon = standing.support_polygon_world
        sim.apply_force("torso", (force, 0.0, 0.0))
        deepest = np.inf
        fallen = False
        for i in range(300):
            if i == 30:
                sim.apply_force("torso", (0.0, 0.0, 0.0))
            sim.command(sim.spec.commanded, sim.spec.home)
            sim.step(PERIOD_S)
            snap = sim.snapshot()
            deepest = min(deepest, signed_distance_inside(polygon, snap.com_world))
            fallen = fallen or snap.fallen
        outcomes[force] = (deepest, fallen, snap.fallen)
    deepest, ever, at_end = outcomes[20.0]
    assert deepest < 0 and ever and at_end
    deepest, ever, at_end = outcomes[5.0]
    assert deepest > 0 and not ever


def test_support_polygon_spans_both_soles_and_contains_the_com(sim: Simulator) -> None:
    """Standing, the support polygon is the counter-clockwise hull of both soles (area and vertices
    as computed from the sole boxes' geometry) and the CoM projection lies inside it."""
    snap = settled(sim)
    polygon = snap.support_polygon_world
    reference = convex_hull_ccw(sole_corners_world(sim))
    assert polygon_area(polygon) > 0  # counter-clockwise
    assert polygon_area(polygon) == pytest.approx(polygon_area(reference), rel=0.02)
    assert 0.16 * 0.18 < polygon_area(polygon) < 0.16 * 0.21  # 160 mm soles, about 195 mm outer width
    # Mutual containment within 2 mm: the two hulls are the same shape.
    assert all(signed_distance_inside(reference, v) > -0.002 for v in polygon)
    assert all(signed_distance_inside(polygon, v) > -0.002 for v in reference)
    assert signed_distance_inside(polygon, snap.com_world) > 0.03


def test_fsr_forces_carry_the_robot_weight_and_vanish_when_lifted(sim: Simulator) -> None:
    """Standing, the eight FSRs together read the robot's weight and both feet are in contact;
    lifted by an upward force larger than its weight, neither foot is."""
    snap = settled(sim)
    weight = sim.model.body_subtreemass[sim.model.body("torso").id] * -sim.model.opt.gravity[2]
    total = snap.fsr_left_n.sum() + snap.fsr_right_n.sum()
    assert total == pytest.approx(weight, rel=0.03)
    assert snap.contact_left and snap.contact_right
    assert len(snap.fsr_left_n) == len(snap.fsr_right_n) == 4
    sim.apply_force("torso", (0.0, 0.0, 1.5 * weight))
    sim.step(0.15)
    sim.apply_force("torso", (0.0, 0.0, 0.0))
    lifted = sim.snapshot()
    assert not lifted.contact_left and not lifted.contact_right
    assert len(lifted.support_polygon_world) == 0


def test_link_frames_and_com_agree_with_the_nao_kinematics(sim: Simulator) -> None:
    """The snapshot's link origins (tibia = knee, foot = ankle) and CoM equal shared.robots.nao's
    forward kinematics at the snapshot's joint angles and base pose (the right leg within the
    slack of the soft HipYawPitch coupling, which the kinematics enforces exactly)."""
    snap = settled(sim)
    pose = NaoKinematics().compute(snap.positions, snap.base_position, snap.base_quaternion)
    assert np.allclose(snap.links["LTibia"].position, pose.key_points["l_knee"], atol=1e-9)
    assert np.allclose(snap.links["LFoot"].position, pose.key_points["l_ankle"], atol=1e-9)
    assert np.allclose(snap.links["RFoot"].position, pose.key_points["r_ankle"], atol=1e-5)
    assert np.allclose(snap.links["torso"].position, pose.key_points["torso"], atol=1e-9)
    assert np.allclose(snap.com_world, pose.com_world, atol=1e-6)
    for frame in snap.links.values():
        assert np.linalg.norm(frame.quaternion) == pytest.approx(1.0, abs=1e-9)
    assert snap.names[snap.names.index("RHipYawPitch")] == "RHipYawPitch"
    assert snap.positions[snap.names.index("RHipYawPitch")] == pytest.approx(
        snap.positions[snap.names.index("LHipYawPitch")], abs=1e-3)


def test_fall_criterion_thresholds() -> None:
    """A torso below 0.18 m or tilted past 50° counts as fallen; an upright 0.32 m torso does not."""
    crit = FallCriterion()
    assert not crit.fallen(0.32, 0.0)
    assert crit.fallen(0.17, 0.0)
    assert crit.fallen(0.32, np.deg2rad(51))
    assert not crit.fallen(0.25, np.deg2rad(30))


def test_state_reader_uses_the_fsr_touch_sensors(sim: Simulator) -> None:
    """The snapshot's FSR forces are the model's touch sensors on the FSR sites, in FL, FR, RL, RR order."""
    snap = settled(sim)
    for side, values in (("L", snap.fsr_left_n), ("R", snap.fsr_right_n)):
        for corner, value in zip(("FL", "FR", "RL", "RR"), values):
            sensor = sim.model.sensor(f"{side}Fsr{corner}")
            assert value == sim.data.sensordata[sensor.adr[0]]
            assert sim.model.sensor_type[sensor.id] == mujoco.mjtSensor.mjSENS_TOUCH
