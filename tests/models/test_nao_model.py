"""NAO model checks: against qibullet's independent URDF, vendor tables, and physics sanity."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from shared.errors import ModelError
from shared.robots import nao

STAND_S = 5.0
PUSH_START_S = 0.5


def _qibullet_urdf() -> Path:
    spec = importlib.util.find_spec("qibullet")
    if spec is None or not spec.submodule_search_locations:
        pytest.skip("qibullet (test-only reference description) is not installed")
    return Path(spec.submodule_search_locations[0]) / "robot_data" / "nao.urdf"


@pytest.fixture(scope="module")
def urdf_model() -> mujoco.MjModel:
    """qibullet's NAO URDF in MuJoCo: meshes dropped, the torso made free (as in our model)."""
    text = _qibullet_urdf().read_text()
    text = re.sub(r"<visual>.*?</visual>", "", text, flags=re.S)
    text = re.sub(r"<collision>.*?</collision>", "", text, flags=re.S)
    fixed = '<joint name="base_link_fixedjoint" type="fixed">'
    assert fixed in text, "qibullet's URDF changed: base_link -> torso joint not found"
    text = text.replace(fixed, '<joint name="base_link_fixedjoint" type="floating">')
    return mujoco.MjModel.from_xml_string(text)


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return nao.load_model(scene=False)


@pytest.fixture(scope="module")
def scene() -> mujoco.MjModel:
    return nao.load_model(scene=True)


def _pose(m: mujoco.MjModel, d: mujoco.MjData, q: dict[str, float]) -> None:
    """Torso at the origin, upright; joints from q; positions and subtree CoMs computed."""
    d.qpos[:] = 0
    free = int(np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0])
    d.qpos[m.jnt_qposadr[free] + 3] = 1.0
    for name, value in q.items():
        d.qpos[m.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)


def _in_torso(m: mujoco.MjModel, d: mujoco.MjData, point: np.ndarray) -> np.ndarray:
    t = m.body("torso").id
    return d.xmat[t].reshape(3, 3).T @ (point - d.xpos[t])


def _random_q(rng: np.random.Generator, limits: dict[str, tuple[float, float]]) -> dict[str, float]:
    q = {name: rng.uniform(lo, hi) for name, (lo, hi) in limits.items()}
    q["RHipYawPitch"] = q["LHipYawPitch"]
    return q


def test_joint_anchors_and_axes_match_qibullet_urdf_within_2mm(model, urdf_model):
    """At 100 random configurations every joint anchor (torso frame) is within 2 mm, axes agree."""
    rng = np.random.default_rng(0)
    d_ours, d_ref = mujoco.MjData(model), mujoco.MjData(urdf_model)
    limits = nao.joint_limits(model)
    worst = 0.0
    for _ in range(100):
        q = _random_q(rng, limits)
        _pose(model, d_ours, q)
        _pose(urdf_model, d_ref, q)
        for name in nao.NAO_JOINTS:
            ours = _in_torso(model, d_ours, d_ours.joint(name).xanchor)
            ref = _in_torso(urdf_model, d_ref, d_ref.joint(name).xanchor)
            worst = max(worst, float(np.linalg.norm(ours - ref)))
            axes = d_ours.joint(name).xaxis, d_ref.joint(name).xaxis
            np.testing.assert_allclose(*axes, atol=1e-5, err_msg=name)
    assert worst < 2e-3, f"worst joint anchor error {worst * 1e3:.3f} mm"


def test_whole_body_com_at_zero_pose_matches_qibullet_urdf_within_1cm(model, urdf_model):
    d_ours, d_ref = mujoco.MjData(model), mujoco.MjData(urdf_model)
    _pose(model, d_ours, {})
    _pose(urdf_model, d_ref, {})
    com_ours = d_ours.subtree_com[model.body("torso").id]
    com_ref = d_ref.subtree_com[0]
    assert np.linalg.norm(com_ours - com_ref) < 0.01, (com_ours, com_ref)


def test_total_mass_is_the_urdf_link_sum_including_the_torso_mujoco_fuses_away(model, urdf_model):
    """Our 5.305 kg = the URDF's links; MuJoCo's plain URDF import loses exactly the torso mass."""
    plain = re.sub(r"<(visual|collision)>.*?</\1>", "", _qibullet_urdf().read_text(), flags=re.S)
    welded = mujoco.MjModel.from_xml_string(plain)
    ours = mujoco.mj_getTotalmass(model)
    assert ours == pytest.approx(mujoco.mj_getTotalmass(urdf_model), abs=1e-3)
    assert ours - mujoco.mj_getTotalmass(welded) == pytest.approx(model.body("torso").mass[0], abs=1e-3)
    assert 5.2 < ours < 5.5  # vendor: 5.18 kg (V4 masses page) .. 5.48 kg (V6 datasheet)


# NAOqi joint tables [deg] (also seed 1, Table 1); HipYawPitch and head/wrist from NAOqi.
VENDOR_LIMITS_DEG = {
    "HeadYaw": (-119.5, 119.5), "HeadPitch": (-38.5, 29.5),
    "LShoulderPitch": (-119.5, 119.5), "LShoulderRoll": (-18, 76), "LElbowYaw": (-119.5, 119.5),
    "LElbowRoll": (-88.5, -2), "LWristYaw": (-104.5, 104.5),
    "RShoulderPitch": (-119.5, 119.5), "RShoulderRoll": (-76, 18), "RElbowYaw": (-119.5, 119.5),
    "RElbowRoll": (2, 88.5), "RWristYaw": (-104.5, 104.5),
    "LHipYawPitch": (-65.62, 42.44), "RHipYawPitch": (-65.62, 42.44),
    "LHipRoll": (-21.74, 45.29), "LHipPitch": (-88.00, 27.73), "LKneePitch": (-5.29, 121.04),
    "LAnklePitch": (-68.15, 52.86), "LAnkleRoll": (-22.79, 44.06),
    "RHipRoll": (-45.29, 21.74), "RHipPitch": (-88.00, 27.73), "RKneePitch": (-5.90, 121.47),
    "RAnklePitch": (-67.97, 53.40), "RAnkleRoll": (-44.06, 22.80),
}


def test_joint_limits_read_from_model_equal_the_vendor_tables(model):
    limits = nao.joint_limits(model)
    assert tuple(limits) == nao.NAO_JOINTS
    for name, (lo, hi) in VENDOR_LIMITS_DEG.items():
        np.testing.assert_allclose(np.rad2deg(limits[name]), (lo, hi), atol=1e-3, err_msg=name)
    assert limits["LHand"] == limits["RHand"] == (0.0, 1.0)


def test_velocity_limits_are_motor_no_load_speed_over_reduction(model):
    """vmax = no-load rpm / reduction (NAOqi motor tables: 8000 rpm legs, 11900 rpm arms/head)."""
    rpm = {201.3: 8000, 130.85: 8000, 150.27: 11900, 173.22: 11900, 50.61: 11900}
    ratio = {
        "HipYawPitch": 201.3, "HipRoll": 201.3, "AnkleRoll": 201.3,
        "HipPitch": 130.85, "KneePitch": 130.85, "AnklePitch": 130.85,
        "ShoulderPitch": 150.27, "ElbowYaw": 150.27, "HeadYaw": 150.27,
        "ShoulderRoll": 173.22, "ElbowRoll": 173.22, "HeadPitch": 173.22, "WristYaw": 50.61,
    }
    vmax = nao.velocity_limits(model)
    for name, value in vmax.items():
        key = name if name.startswith("Head") else name[1:]
        if key == "Hand":
            continue
        expected = rpm[ratio[key]] / ratio[key] * 2 * np.pi / 60
        assert value == pytest.approx(expected, rel=5e-3), name


def test_actuators_are_the_25_motors_with_force_limits(model):
    names = [model.actuator(i).name for i in range(model.nu)]
    assert names == list(nao.ACTUATED_JOINTS)
    assert np.all(model.actuator_forcerange[:, 1] > 0)
    for i in range(model.nu):
        np.testing.assert_allclose(model.actuator_ctrlrange[i], model.joint(names[i]).range)


@pytest.mark.parametrize("scene_path", sorted(nao.MODEL_DIR.glob("scene*.xml")), ids=lambda p: p.name)
def test_scene_steps_1s_under_random_control_without_warnings(scene_path):
    m = mujoco.MjModel.from_xml_path(str(scene_path))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    lo, hi = m.actuator_ctrlrange.T
    for key in range(max(m.nkey, 1)):
        if m.nkey:
            mujoco.mj_resetDataKeyframe(m, d, key)
        for step in range(int(round(1.0 / m.opt.timestep))):
            if step % 25 == 0:
                d.ctrl[:] = rng.uniform(lo, hi)
            mujoco.mj_step(m, d)
        assert np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))
        assert [w.number for w in d.warning] == [0] * len(d.warning)


def test_model_folder_has_xml_scene_and_readme():
    for name in ("nao.xml", "scene.xml", "README.md"):
        assert (nao.MODEL_DIR / name).is_file(), name


def _stand(scene: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(scene)
    mujoco.mj_resetDataKeyframe(scene, d, scene.key("stand").id)
    mujoco.mj_forward(scene, d)
    return d


def _tilt_deg(d: mujoco.MjData, torso: int) -> float:
    return float(np.degrees(np.arccos(np.clip(d.xmat[torso].reshape(3, 3)[2, 2], -1, 1))))


def test_stand_keyframe_has_both_soles_flat_on_the_floor(scene):
    d = _stand(scene)
    for foot in ("l_foot", "r_foot"):
        assert abs(d.site(foot).xpos[2]) < 1e-4
        np.testing.assert_allclose(d.site(foot).xmat.reshape(3, 3)[:, 2], [0, 0, 1], atol=1e-6)
    assert [scene.geom(c.geom1).name for c in d.contact[: d.ncon]].count("floor") == d.ncon


def test_nao_stands_5s_in_its_stand_pose(scene):
    d = _stand(scene)
    torso = scene.body("torso").id
    z0 = d.xpos[torso, 2]
    while d.time < STAND_S:
        mujoco.mj_step(scene, d)
        assert abs(d.xpos[torso, 2] - z0) < 0.01 and _tilt_deg(d, torso) < 3.0, d.time
    weight = sum(d.sensor(s).data[0] for s in nao.FSR_SITES)
    assert weight == pytest.approx(mujoco.mj_getTotalmass(scene) * 9.81, rel=0.02)


def _push(scene: mujoco.MjModel, force_n: float, duration_s: float, until_s: float = 3.0):
    """Push the torso forward; return (max CoM x beyond the toes [m], final torso height, tilt)."""
    d = _stand(scene)
    torso = scene.body("torso").id
    sole = scene.geom("l_sole")
    toe_x = d.geom("l_sole").xpos[0] + sole.size[0]
    beyond = -np.inf
    while d.time < until_s:
        pushing = PUSH_START_S <= d.time < PUSH_START_S + duration_s
        d.xfrc_applied[torso, 0] = force_n if pushing else 0.0
        mujoco.mj_step(scene, d)
        beyond = max(beyond, d.subtree_com[torso, 0] - toe_x)
    return beyond, d.xpos[torso, 2], _tilt_deg(d, torso)


def test_a_small_push_is_absorbed(scene):
    beyond, height, tilt = _push(scene, force_n=3.0, duration_s=0.1)
    assert beyond < 0 and height > 0.3 and tilt < 3.0


def test_a_push_past_the_support_polygon_topples_the_robot(scene):
    beyond, height, tilt = _push(scene, force_n=20.0, duration_s=0.25)
    assert beyond > 0 and height < 0.15 and tilt > 60.0


@pytest.mark.parametrize("lean", [-0.5, -0.15])
def test_an_ankle_lean_falls_exactly_when_its_static_com_leaves_the_feet(scene, lean):
    """Static CoM from kinematics (feet flat) predicts whether the ramped lean topples the sim."""
    target = nao.stand_pose(scene)
    for ankle in ("LAnklePitch", "RAnklePitch"):
        target[ankle] += lean
    # Feet flat: the sagittal pitch chain sums to zero, so the torso pitches by -lean.
    quat = np.array([np.cos(-lean / 2), 0.0, np.sin(-lean / 2), 0.0])
    pose = nao.NaoKinematics().compute(target, base_quat=quat)
    static_offset = pose.com_world[0] - pose.key_points["l_foot"][0]
    toe = 0.025 + scene.geom("l_sole").size[0]  # sole box centre is 25 mm ahead of the ankle
    predicted_fall = static_offset > toe

    d = _stand(scene)
    start = d.ctrl.copy()
    torso = scene.body("torso").id
    while d.time < 4.0:
        ramp = min(d.time / 2.0, 1.0) * lean
        for ankle in ("LAnklePitch", "RAnklePitch"):
            d.ctrl[scene.actuator(ankle).id] = start[scene.actuator(ankle).id] + ramp
        mujoco.mj_step(scene, d)
    fell = d.xpos[torso, 2] < 0.15
    assert fell == predicted_fall, (lean, static_offset, toe)


def test_hip_yaw_pitch_twins_stay_equal_under_command_and_random_control(scene):
    d = _stand(scene)
    rng = np.random.default_rng(2)
    lo, hi = scene.actuator_ctrlrange.T
    left, right = scene.joint("LHipYawPitch").qposadr[0], scene.joint("RHipYawPitch").qposadr[0]
    d.ctrl[scene.actuator("LHipYawPitch").id] = -0.5
    worst = 0.0
    for step in range(1000):
        if step >= 500 and step % 25 == 0:
            d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(scene, d)
        worst = max(worst, abs(d.qpos[left] - d.qpos[right]))
        if step == 499:
            assert d.qpos[left] == pytest.approx(-0.5, abs=0.05)  # the one motor moved both
    assert worst < 2e-3


def test_arms_collide_with_torso_and_legs_but_not_at_stand_or_zero_pose(model):
    d = mujoco.MjData(model)

    def pairs(q):
        _pose(model, d, q)
        mujoco.mj_collision(model, d)
        names = model.geom
        return {tuple(sorted((names(c.geom1).name, names(c.geom2).name))) for c in d.contact[: d.ncon]}

    assert pairs({}) == set()
    assert pairs(nao.stand_pose()) == set()
    hit = pairs({"LShoulderPitch": 1.5, "LShoulderRoll": -0.3, "LElbowRoll": -0.03})
    assert ("l_forearm", "torso") in hit and ("l_hand", "l_thigh") in hit


def test_key_points_sit_on_the_urdf_joint_anchors(urdf_model):
    """l_elbow is the URDF's LElbowYaw anchor, l_hand its LHand anchor, etc. (torso frame)."""
    anchors = {"l_shoulder": "LShoulderPitch", "l_elbow": "LElbowYaw", "l_wrist": "LWristYaw",
               "l_hand": "LHand", "r_elbow": "RElbowYaw", "l_hip": "LHipYawPitch", "l_knee": "LKneePitch",
               "l_ankle": "LAnklePitch", "r_ankle": "RAnklePitch", "neck": "HeadYaw"}
    rng = np.random.default_rng(3)
    q = _random_q(rng, nao.joint_limits())
    pose = nao.NaoKinematics().compute(q)
    d_ref = mujoco.MjData(urdf_model)
    _pose(urdf_model, d_ref, q)
    for point, joint in anchors.items():
        ref = _in_torso(urdf_model, d_ref, d_ref.joint(joint).xanchor)
        np.testing.assert_allclose(pose.key_points[point], ref, atol=5e-4, err_msg=point)
    ankle = d_ref.body("l_ankle")
    sole = _in_torso(urdf_model, d_ref, ankle.xpos + ankle.xmat.reshape(3, 3) @ [0, 0, -0.04511])
    np.testing.assert_allclose(pose.key_points["l_foot"], sole, atol=1e-6)


def test_key_points_and_com_move_rigidly_with_the_base_pose():
    kin = nao.NaoKinematics()
    q = nao.stand_pose()
    here = kin.compute(q)
    angle = 0.7
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    quat = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    shift = np.array([0.4, -1.2, 0.33])
    moved = kin.compute(q, base_pos=shift, base_quat=quat)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, quat)
    rot = rot.reshape(3, 3)
    for name in nao.KEY_POINTS:
        np.testing.assert_allclose(moved.key_points[name], rot @ here.key_points[name] + shift, atol=1e-9)
    np.testing.assert_allclose(moved.com_world, rot @ here.com_world + shift, atol=1e-9)


def test_joint_vector_follows_naoqi_rules_and_rejects_bad_input():
    vec = nao.joint_vector({"LHipYawPitch": -0.3, "RHipYawPitch": 0.2, "HeadYaw": 0.1})
    assert vec[nao.NAO_JOINTS.index("RHipYawPitch")] == -0.3  # LHipYawPitch wins, as in NAOqi
    assert vec[nao.NAO_JOINTS.index("HeadYaw")] == 0.1 and vec[nao.NAO_JOINTS.index("LKneePitch")] == 0.0
    np.testing.assert_array_equal(nao.joint_vector(list(vec)), vec)
    with pytest.raises(ModelError, match="LShoulderPitch"):
        nao.joint_vector({"LElbow": 0.0})
    with pytest.raises(ModelError, match="26"):
        nao.joint_vector([0.0] * 25)
    with pytest.raises(ModelError, match="HeadPitch"):
        nao.joint_vector({"HeadPitch": float("nan")})
    with pytest.raises(ModelError, match="quaternion"):
        nao.NaoKinematics().compute({}, base_quat=[0, 0, 0, 0])


def test_stand_pose_is_the_keyframe_and_inside_the_limits(scene):
    pose = nao.stand_pose(scene)
    limits = nao.joint_limits(scene)
    assert tuple(pose) == nao.NAO_JOINTS
    assert all(limits[n][0] <= v <= limits[n][1] for n, v in pose.items())
    assert pose["LKneePitch"] > 0.3 and pose["RKneePitch"] > 0.3  # knees bent
    with pytest.raises(ModelError, match="stand"):
        nao.stand_pose(nao.load_model(scene=False))
