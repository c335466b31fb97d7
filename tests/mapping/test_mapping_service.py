"""motion-mapping contract: skeleton frames in -> targets, mode and walk out; garbage rejected; no NaN."""

from __future__ import annotations

import math
import time

import numpy as np

from services.evaluation.nao_links import NaoSkeleton, to_camera
from shared import codec
from shared.messages import JointTargets, SkeletonFrame, SupportMode

SERVICE = ("services.motion_mapping", "motion-mapping")
POSE = {"LShoulderPitch": 0.4, "LShoulderRoll": 0.5, "LElbowYaw": -0.7, "LElbowRoll": -0.9,
        "RShoulderPitch": 1.0, "RShoulderRoll": -0.3, "RElbowYaw": 0.6, "RElbowRoll": 0.8}


def _frame(i: int, points: np.ndarray, tracking=None, stamp=None) -> bytes:
    return codec.encode(SkeletonFrame.build(origin_stamp_s=stamp or time.time(), body_id=1, frame_index=i,
                                            positions_camera=tuple(points.ravel().tolist()), tracking=tracking or ("tracked",) * 25))


def test_a_robot_shaped_person_maps_back_onto_the_robots_arm_angles(session, start_service, collect):
    start_service(*SERVICE)
    targets, modes = collect("mimic/nao/targets"), collect("mimic/nao/mode")
    points = to_camera(NaoSkeleton.default().pose(POSE))
    pub = session.declare_publisher("mimic/capture/skeleton")
    time.sleep(0.3)
    for i in range(5):
        pub.put(_frame(i, points))
        time.sleep(0.035)
    got = [codec.decode(p, JointTargets) for _, p, _ in targets.wait_for(5)]
    assert [t.frame_index for t in got] == list(range(5))
    angles = got[-1].as_dict()
    for joint, value in POSE.items():
        assert math.isclose(angles[joint], value, abs_tol=1e-6), (joint, angles[joint], value)
    assert got[-1].header.version == JointTargets.VERSION
    assert got[-1].torso_tilt is not None and max(map(abs, got[-1].torso_tilt)) < 1e-6, "an upright NAO-shaped person"
    mode = codec.decode(modes.wait_for(1)[0][1], SupportMode)
    assert mode.mode == "double"


def test_untracked_points_hold_the_chain_and_say_so(session, start_service, collect):
    start_service(*SERVICE)
    targets = collect("mimic/nao/targets")
    points = to_camera(NaoSkeleton.default().pose(POSE))
    moved = to_camera(NaoSkeleton.default().pose({**POSE, "LElbowRoll": -0.3}))
    pub = session.declare_publisher("mimic/capture/skeleton")
    time.sleep(0.3)
    pub.put(_frame(0, points))
    time.sleep(0.05)
    tracking = ["tracked"] * 25
    tracking[6] = "not_tracked"  # WristLeft
    pub.put(_frame(1, moved, tuple(tracking)))
    got = [codec.decode(p, JointTargets) for _, p, _ in targets.wait_for(2)]
    second = got[1]
    assert any(h.startswith("left_arm") for h in second.held_chains)
    assert math.isclose(second.as_dict()["LElbowRoll"], POSE["LElbowRoll"], abs_tol=1e-6)
    assert all(math.isfinite(v) for v in second.positions)


def test_garbage_and_wrong_schema_are_rejected_and_the_service_keeps_mapping(session, start_service, collect):
    svc = start_service(*SERVICE)
    targets = collect("mimic/nao/targets")
    pub = session.declare_publisher("mimic/capture/skeleton")
    time.sleep(0.3)
    pub.put(b"garbage")
    bad = SkeletonFrame.build(body_id=1, frame_index=0, positions_camera=(0.0,) * 75, tracking=("tracked",) * 25).model_dump(mode="python")
    bad["positions_camera"] = (float("nan"),) * 75
    pub.put(codec.msgpack.packb(codec._pack_floats(bad)))
    pub.put(_frame(0, to_camera(NaoSkeleton.default().pose(POSE))))
    assert len(targets.wait_for(1)) == 1
    health = svc.health(session)
    assert health["rejected"]["mimic/capture/skeleton"] == 2
    assert any("finite" in r for r in health["last_rejections"])
    assert svc.proc.poll() is None


def test_the_upper_frame_blend_flag_reads_the_arms_in_the_pelvis_frame(session, start_service, collect):
    """--upper-frame-blend 0: a person whose chest is turned against the pelvis gets the arm angles
    the in-process mapper gives at blend 0, not the seed's (which equal POSE, read off the chest)."""
    from scipy.spatial.transform import Rotation

    from services.motion_mapping.mapper import MapperSettings, MotionMapper
    from shared.robots.nao import joint_limits
    from shared.skeleton import JOINT_INDEX as J

    points = to_camera(NaoSkeleton.default().pose(POSE))
    chest = [J[n] for n in ("SpineShoulder", "Neck", "Head")] + [
        J[p + s] for s in ("Left", "Right") for p in ("Shoulder", "Elbow", "Wrist", "Hand", "HandTip", "Thumb")]
    pivot = points[J["SpineMid"]]
    points[chest] = (points[chest] - pivot) @ Rotation.from_rotvec([0.0, 0.4, 0.0]).as_matrix().T + pivot
    expected = MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=0.0)).step(points, 0.0).angles
    svc = start_service(*SERVICE, "--upper-frame-blend", "0")
    assert svc.health(session)["detail"]["mapping"] == {"method": "ga_lvvj", "upper_frame_blend": 0.0, "heading_window_s": 0.0}
    targets = collect("mimic/nao/targets")
    pub = session.declare_publisher("mimic/capture/skeleton")
    time.sleep(0.3)
    pub.put(_frame(0, points))
    angles = codec.decode(targets.wait_for(1)[0][1], JointTargets).as_dict()
    for joint in POSE:
        assert math.isclose(angles[joint], expected[joint], abs_tol=1e-9), (joint, angles[joint], expected[joint])
    assert max(abs(angles[j] - POSE[j]) for j in POSE) > 0.1, "the seed's mapping would have given POSE"
