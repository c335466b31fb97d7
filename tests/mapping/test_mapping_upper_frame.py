"""The frame the arms and the head are read in (MapperSettings.upper_frame_blend, upper_frame.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from services.capture_replay.readers import read_recording
from services.evaluation.nao_links import NaoSkeleton, to_camera
from services.evaluation.similarity import align_lower_torso, similarity
from services.motion_mapping import ga_lvvj
from services.motion_mapping.mapper import MapperSettings, MotionMapper, TARGET_JOINTS
from services.motion_mapping.upper_frame import lower_torso_frame, reframe_upper, reframe_upper_frame, upper_torso_frame
from shared.robots.nao import joint_limits, stand_pose
from shared.skeleton import JOINT_INDEX as J
from shared.skeleton import TrackingState

ARMS = ga_lvvj.ARM_L + ga_lvvj.ARM_R
ARM_LINKS = [0, 1, 2, 3]  # upper arms, lower arms in similarity.LINKS
#: the points above the waist that turn with a person's chest
CHEST = [J[n] for n in ("SpineShoulder", "Neck", "Head")] + [
    J[p + s] for s in ("Left", "Right") for p in ("Shoulder", "Elbow", "Wrist", "Hand", "HandTip", "Thumb")]
POSE = {**stand_pose(), "LShoulderPitch": 0.6, "LShoulderRoll": 0.35, "LElbowYaw": -0.8, "LElbowRoll": -0.9,
        "RShoulderPitch": 1.1, "RShoulderRoll": -0.25, "RElbowYaw": 0.5, "RElbowRoll": 0.7}


@pytest.fixture(scope="module")
def skel():
    return NaoSkeleton.default()


def _twisted(points: np.ndarray, rotvec) -> np.ndarray:
    """A person whose chest (and everything it carries) is turned by ``rotvec`` about SpineMid."""
    out = points.copy()
    pivot = points[J["SpineMid"]]
    out[CHEST] = (points[CHEST] - pivot) @ Rotation.from_rotvec(rotvec).as_matrix().T + pivot
    return out


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(Rotation.from_matrix(a.T @ b).as_rotvec()))


def _arm_angles(mapper: MotionMapper, person: np.ndarray) -> dict[str, float]:
    return {k: v for k, v in mapper.step(person, 0.0).angles.items() if k in ARMS}


def test_the_blended_path_tends_to_the_seed_mapping_at_one() -> None:
    """Blend 1 skips the reframing; a blend a hair below 1 runs it (both paths, stream and batch) and
    must land on the seed's angles, so the two code paths agree where they meet."""
    seq = read_recording("deepmimic:dance_a")
    assert np.array_equal(reframe_upper(seq.positions, 1.0), seq.positions)
    seed = MotionMapper(joint_limits()).map_sequence(seq)
    near = MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=1.0 - 1e-9)).map_sequence(seq)
    assert np.allclose(near.angles, seed.angles, atol=1e-6)
    stream_seed, stream_near = MotionMapper(joint_limits()), MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=1.0 - 1e-9))
    for k in range(len(seq)):
        a = stream_seed.step(seq.positions[k], float(seq.times[k]), tracking=seq.tracking[k]).angles
        b = stream_near.step(seq.positions[k], float(seq.times[k]), tracking=seq.tracking[k]).angles
        assert a == pytest.approx(b, abs=1e-6)


def test_an_untwisted_person_maps_the_same_at_any_blend(skel) -> None:
    """Chest and pelvis in one frame (a NAO skeleton): nothing to blend, the same angles."""
    person = to_camera(skel.pose(POSE))
    base = _arm_angles(MotionMapper(joint_limits()), person)
    for blend in (0.0, 0.3, 0.7):
        got = _arm_angles(MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=blend)), person)
        assert got == pytest.approx(base, abs=1e-9)


@pytest.mark.parametrize("rotvec", [(0.0, 0.45, 0.0), (0.2, 0.3, -0.15), (-0.3, 0.0, 0.2)])
def test_the_virtual_upper_torso_sits_the_blend_of_the_way_from_the_pelvis(skel, rotvec) -> None:
    """The frame turns along the geodesic between the two torso frames (0 on the pelvis, 0.5 half
    way); the arms' link vectors stay what they were."""
    person = _twisted(to_camera(skel.pose(POSE)), rotvec)
    lower, upper = lower_torso_frame(person), upper_torso_frame(person)
    total = _angle(lower, upper)
    assert total > 0.2
    for blend in (0.0, 0.25, 0.5):
        virtual = reframe_upper(person, blend)
        frame = upper_torso_frame(virtual)
        assert _angle(lower, frame) == pytest.approx(blend * total, abs=1e-9)
        assert _angle(frame, upper) == pytest.approx((1 - blend) * total, abs=1e-9)
        for side in ("Left", "Right"):
            for a, b in (("Shoulder", "Elbow"), ("Elbow", "Wrist"), ("Wrist", "Hand")):
                assert np.allclose(virtual[J[b + side]] - virtual[J[a + side]], person[J[b + side]] - person[J[a + side]])
        for name in ("SpineBase", "HipLeft", "HipRight", "KneeLeft", "Neck", "Head"):
            assert np.array_equal(virtual[J[name]], person[J[name]])


def test_blend_zero_points_the_arms_where_a_twisted_person_points_them(skel) -> None:
    """A person whose chest is turned 0.45 rad against the pelvis: the seed's mapping copies the arms
    relative to the chest, so a NAO whose torso is on the person's pelvis points them 0.45 rad off
    (WBF); read in the pelvis frame (blend 0) they point where the person's do, and the local,
    chest-relative similarity (LLF) is what gives."""
    person = _twisted(to_camera(skel.pose(POSE)), (0.0, 0.45, 0.0))  # about the camera's y: a turn about the spine
    scores = {}
    for blend in (1.0, 0.0):
        angles = {**stand_pose(), **_arm_angles(MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=blend)), person)}
        robot = align_lower_torso(to_camera(skel.pose(angles)), person)
        s = similarity(person, robot)
        scores[blend] = (s.wbf_links[ARM_LINKS], s.llf_links[ARM_LINKS])
    wbf_seed, llf_seed = scores[1.0]
    wbf_pelvis, llf_pelvis = scores[0.0]
    assert np.all(llf_seed > 1 - 1e-9) and np.all(wbf_pelvis > 1 - 1e-9)
    assert np.all(wbf_seed < 0.99) and np.all(llf_pelvis < 0.99)


def test_on_real_mocap_blend_zero_raises_the_arms_wbf_and_lowers_their_llf(skel) -> None:
    """The dance_a clip twists and bends the chest against the pelvis: mapping only (the NAO posed at the
    targets on the person's lower torso), the arm links' mean WBF rises and their LLF falls."""
    seq = read_recording("deepmimic:dance_a")
    out = {}
    for blend in (1.0, 0.0):
        mapped = MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=blend)).map_sequence(seq)
        sims = [similarity(p, align_lower_torso(to_camera(skel.pose(dict(zip(TARGET_JOINTS, a)))), p))
                for p, a in zip(seq.positions, mapped.angles)]
        out[blend] = (np.mean([s.wbf_links[ARM_LINKS] for s in sims]), np.mean([s.llf_links[ARM_LINKS] for s in sims]))
    assert out[0.0][0] > out[1.0][0] + 0.03
    assert out[0.0][1] < out[1.0][1] - 0.01


def test_untracked_hips_hold_the_arms_below_blend_one_only(skel) -> None:
    """Below 1 the arms' frame needs the lower torso: hips not tracked hold the arm and head chains
    (the seed's mapping does not read the hips for the arms and goes on)."""
    person = _twisted(to_camera(skel.pose(POSE)), (0.0, 0.3, 0.0))
    tracking = np.full(25, int(TrackingState.TRACKED))
    tracking[[J["HipLeft"], J["HipRight"]]] = int(TrackingState.NOT_TRACKED)
    seed = MotionMapper(joint_limits()).step(person, 0.0, tracking=tracking)
    blended = MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=0.0)).step(person, 0.0, tracking=tracking)
    assert {"left_arm", "right_arm"} & set(seed.held) == set()
    assert {"left_arm", "right_arm", "head"} <= set(blended.held)
    assert all(np.isfinite(v) for v in blended.angles.values())


def test_a_degenerate_lower_torso_gives_nan_arms_not_garbage(skel) -> None:
    person = to_camera(skel.pose(POSE))
    person[J["HipLeft"]] = person[J["HipRight"]] = person[J["SpineBase"]]  # no hip line
    virtual = reframe_upper(person, 0.5)
    assert np.isnan(virtual[J["ElbowLeft"]]).all() and np.isnan(virtual[J["ShoulderRight"]]).all()
    assert np.array_equal(virtual[J["KneeLeft"]], person[J["KneeLeft"]])
    out = MotionMapper(joint_limits(), MapperSettings(upper_frame_blend=0.5)).step(person, 0.0)
    assert {"left_arm", "right_arm"} <= set(out.held) and all(np.isfinite(v) for v in out.angles.values())


def test_the_float_path_equals_the_numpy_path_frame_by_frame() -> None:
    """reframe_upper_frame (the streaming path on Python floats) against reframe_upper on every frame
    of a real clip at several blends, and on a degenerate frame."""
    seq = read_recording("deepmimic:dance_a")
    for blend in (0.0, 0.35, 0.8):
        batch = reframe_upper(seq.positions, blend)
        for k in range(len(seq)):
            assert np.allclose(np.array(reframe_upper_frame(seq.positions[k].tolist(), blend)), batch[k], atol=1e-12)
    bad = seq.positions[0].copy()
    bad[J["ShoulderLeft"]] = bad[J["ShoulderRight"]]
    assert np.array_equal(np.isnan(np.array(reframe_upper_frame(bad.tolist(), 0.5))), np.isnan(reframe_upper(bad, 0.5)))


def test_the_streaming_and_batch_paths_agree_below_one() -> None:
    seq = read_recording("deepmimic:dance_a")
    settings = MapperSettings(upper_frame_blend=0.4)
    batch = MotionMapper(joint_limits(), settings).map_sequence(seq)
    stream = MotionMapper(joint_limits(), settings)
    for k in range(len(seq)):
        contacts = None if seq.contacts is None else (bool(seq.contacts[k, 0]), bool(seq.contacts[k, 1]))
        r = stream.step(seq.positions[k], float(seq.times[k]), seq.tracking[k], (seq.hand_left[k], seq.hand_right[k]),
                        contacts=contacts)
        assert np.allclose([r.angles[n] for n in TARGET_JOINTS], batch.angles[k], atol=1e-9)


@pytest.mark.parametrize("kwargs, words", [({"upper_frame_blend": 1.5}, "[0, 1]"), ({"upper_frame_blend": -0.1}, "[0, 1]"),
                                           ({"method": "euler", "upper_frame_blend": 0.5}, "GA-LVVJ mapping only")])
def test_bad_blends_are_refused_with_a_reason(kwargs, words) -> None:
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        MapperSettings(**kwargs)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        reframe_upper(np.zeros((25, 3)), 2.0)
