"""Jaco2 model checks: kinematics against dm_control's Kinova arm, limits, and menagerie-style scene tests."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from shared.robots.jaco2 import (
    JACO2_JOINTS,
    MODEL_DIR,
    Jaco2Kinematics,
    home_pose,
    joint_limits,
    load_model,
    velocity_limits,
)

DM_CONTROL_ARM = (
    Path(mujoco.__file__).resolve().parents[1] / "dm_control" / "third_party" / "kinova" / "jaco_arm.xml"
)


@pytest.fixture(scope="module")
def reference():
    if not DM_CONTROL_ARM.is_file():
        pytest.skip(f"dm_control's Kinova arm is not installed at {DM_CONTROL_ARM}")
    model = mujoco.MjModel.from_xml_path(str(DM_CONTROL_ARM))
    return model, mujoco.MjData(model)


def _random_angles(rng, n):
    q = rng.uniform(0.0, 2 * np.pi, size=(n, 6))
    q[:, 1] = rng.uniform(0.820305, 5.462881, n)
    q[:, 2] = rng.uniform(0.331613, 5.951573, n)
    return q


def test_joint_anchors_match_dm_control_within_2mm(reference):
    """At random joint angles every joint anchor, relative to the base, is within 2 mm of dm_control's."""
    ref_model, ref_data = reference
    model = load_model(scene=False)
    data = mujoco.MjData(model)
    ids = [model.joint(n).id for n in JACO2_JOINTS]
    ref_ids = [ref_model.joint(n).id for n in JACO2_JOINTS]
    worst = 0.0
    for q in _random_angles(np.random.default_rng(0), 200):
        data.qpos[:6] = q
        ref_data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_kinematics(ref_model, ref_data)
        ours = data.xanchor[ids] - data.xpos[model.body("base").id]
        theirs = ref_data.xanchor[ref_ids] - ref_data.xpos[ref_model.body("b_base").id]
        worst = max(worst, float(np.abs(ours - theirs).max()))
        # axes are parallel and point the same way (same sign convention)
        assert np.all(np.sum(data.xaxis[ids] * ref_data.xaxis[ref_ids], axis=1) > 1 - 1e-9)
    assert worst < 0.002


def test_end_effector_is_dm_control_gripsite_within_2mm(reference):
    """Our end effector (DH frame 6) lies where dm_control's hand puts its gripsite (0.159 m past joint 6)."""
    ref_model, ref_data = reference
    kin = Jaco2Kinematics()
    b6 = ref_model.body("b_6").id
    for q in _random_angles(np.random.default_rng(1), 50):
        ref_data.qpos[:] = q
        mujoco.mj_kinematics(ref_model, ref_data)
        grip = ref_data.xpos[b6] + ref_data.xmat[b6].reshape(3, 3) @ np.array([0.0, -0.0001, -0.159])
        assert np.linalg.norm(kin.points(q).end_effector - grip) < 0.002


def test_link_lengths_are_the_dh_lengths_at_any_pose():
    """|X3−X2| = D2, |X5−X4| = D4, |X6−X5| = D5, |E−X6| = D6 and X2 is D1 above the base, for any q."""
    kin = Jaco2Kinematics()
    for q in _random_angles(np.random.default_rng(2), 50):
        p = kin.points(q)
        assert np.linalg.norm(p.x3 - p.x2) == pytest.approx(0.4100, abs=1e-6)
        assert np.linalg.norm(p.x5 - p.x4) == pytest.approx(0.0741, abs=1e-4)
        assert np.linalg.norm(p.x6 - p.x5) == pytest.approx(0.0741, abs=1e-4)
        assert np.linalg.norm(p.end_effector - p.x6) == pytest.approx(0.1600, abs=1e-6)
        assert p.x2[2] == pytest.approx(0.2755, abs=1e-9)


def test_limits_are_kinovas():
    """Joint 2 is limited to 47°–313°, joint 3 to 19°–341°, joints 1, 4, 5, 6 are continuous."""
    limits = joint_limits()
    np.testing.assert_allclose(np.degrees(limits.lower[1:3]), [47.0, 19.0], atol=1e-4)
    np.testing.assert_allclose(np.degrees(limits.upper[1:3]), [313.0, 341.0], atol=1e-4)
    assert np.all(np.isinf(limits.lower[[0, 3, 4, 5]])) and np.all(np.isinf(limits.upper[[0, 3, 4, 5]]))


def test_velocity_limits_are_36_and_48_degrees_per_second():
    """The model stores 36°/s for joints 1–3 and 48°/s for joints 4–6."""
    np.testing.assert_allclose(np.degrees(velocity_limits()), [36, 36, 36, 48, 48, 48], atol=1e-3)


def test_candle_is_upright():
    """q2 = q3 = π puts elbow and wrist straight above the shoulder (Kinova's candle)."""
    p = Jaco2Kinematics().points(np.array([0.0, np.pi, np.pi, 0.0, 0.0, 0.0]))
    assert np.hypot(*(p.x3 - p.x2)[:2]) < 1e-9 and p.x3[2] - p.x2[2] == pytest.approx(0.41)
    assert p.x4[2] == pytest.approx(0.2755 + 0.41 + 0.2073, abs=1e-6)


def test_home_pose_is_inside_the_limits_and_collision_free():
    """Kinova's home pose respects the joint limits and has no penetrating contact in the scene."""
    q = home_pose()
    limits = joint_limits()
    assert np.all(q >= np.where(np.isinf(limits.lower), -np.inf, limits.lower))
    assert np.all(q <= limits.upper)
    model = load_model(scene=True)
    data = mujoco.MjData(model)
    data.qpos[:6] = q
    mujoco.mj_forward(model, data)
    assert not np.any(data.contact.dist[: data.ncon] < 0)


@pytest.mark.parametrize("scene", sorted(MODEL_DIR.glob("scene*.xml")), ids=lambda p: p.name)
def test_scene_steps_one_second_under_random_control_without_warnings(scene):
    """Every scene compiles and steps 1 s of random position targets with no MuJoCo warning."""
    model = mujoco.MjModel.from_xml_path(str(scene))
    data = mujoco.MjData(model)
    data.qpos[:6] = home_pose(model)
    rng = np.random.default_rng(0)
    low, high = model.actuator_ctrlrange.T
    for step in range(int(round(1.0 / model.opt.timestep))):
        if step % 50 == 0:
            data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert np.all(data.warning.number == 0), data.warning.number
    assert np.all(np.isfinite(data.qpos))


def test_model_folder_has_xml_scene_and_readme():
    """models/jaco2 holds jaco2.xml, scene.xml and README.md."""
    for name in ("jaco2.xml", "scene.xml", "README.md"):
        assert (MODEL_DIR / name).is_file(), name
