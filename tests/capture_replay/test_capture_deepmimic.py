"""DeepMimic clips: FK against pybullet's, rigid bones, human size, floor, facing, contacts, resampling."""

from __future__ import annotations

import json

import numpy as np
import pytest

from services.capture_replay.readers import humanoid3d as h3d
from services.capture_replay.readers import read_recording
from services.capture_replay.readers.deepmimic import DEV_CLIPS, deepmimic_clip, read_deepmimic
from services.capture_replay.readers.placement import Placement
from shared.errors import RecordingError
from shared.skeleton import JOINT_INDEX as J

BONES = [("SpineBase", "SpineMid"), ("SpineMid", "SpineShoulder"), ("SpineShoulder", "Head"), ("Neck", "Head")] + [
    (a + s, b + s) for s in ("Left", "Right") for a, b in (
        ("Shoulder", "Elbow"), ("Elbow", "Wrist"), ("Wrist", "Hand"), ("Wrist", "HandTip"), ("Hand", "Thumb"),
        ("Hip", "Knee"), ("Knee", "Ankle"), ("Ankle", "Foot"))
]
FLOOR_Y = -Placement().sensor_height_m


@pytest.fixture(scope="module")
def clips():
    return {name: read_deepmimic(name) for name in DEV_CLIPS}


def test_humanoid_fk_matches_pybullets_fk_of_the_same_urdf():
    """Our FK of humanoid.urdf puts every joint where pybullet puts the link frame (1e-6 m), on walk frames."""
    pybullet = pytest.importorskip("pybullet")
    frames = np.array(json.loads(deepmimic_clip("walk").read_text())["Frames"])[::7]
    model = h3d.load_humanoid()
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(h3d.default_urdf()), globalScaling=h3d.URDF_SCALE, physicsClientId=client)
        index = {pybullet.getJointInfo(body, j, physicsClientId=client)[1].decode(): j
                 for j in range(pybullet.getNumJoints(body, physicsClientId=client))}
        for frame in frames:
            col, local = 8, {}
            for name, _, width in h3d.FRAME_JOINTS:
                v = frame[col:col + width]
                local[name] = v[[1, 2, 3, 0]][None] if width == 4 else v[:1]
                target = list(local[name][0]) if width == 4 else [float(v[0])]
                pybullet.resetJointStateMultiDof(body, index[name], target, physicsClientId=client)
                col += width
            quat = frame[[5, 6, 7, 4]]
            pybullet.resetBasePositionAndOrientation(body, frame[1:4], quat, physicsClientId=client)
            pose = h3d.forward_kinematics(model, frame[None, 1:4], quat[None], local)
            for name in [n for n, _, _ in h3d.FRAME_JOINTS] + [n for n, _ in h3d.FIXED_JOINTS]:
                ref = pybullet.getLinkState(body, index[name], computeForwardKinematics=True, physicsClientId=client)[4]
                np.testing.assert_allclose(pose.positions[name][0], ref, atol=1e-6, err_msg=name)
    finally:
        pybullet.disconnect(client)


@pytest.mark.parametrize("name", DEV_CLIPS)
def test_bone_lengths_stay_constant_over_a_clip(clips, name):
    """Rigid FK: every Kinect bone keeps its length to 1e-9 m through the whole clip."""
    p = clips[name].positions
    for a, b in BONES:
        length = np.linalg.norm(p[:, J[a]] - p[:, J[b]], axis=1)
        assert np.ptp(length) < 1e-9, (a, b, np.ptp(length))


def test_the_walker_has_a_human_stature(clips):
    """Head centre height above the floor plus the head radius is 1.5-1.9 m at the walk's tallest frame."""
    head_radius = h3d.load_humanoid().head_radius
    stature = float((clips["walk"].positions[:, J["Head"], 1] - FLOOR_Y).max()) + head_radius
    assert 1.5 <= stature <= 1.9, stature


def test_walking_feet_stay_near_the_floor(clips):
    """In walk the lower ankle is within 12 cm of the floor in every frame, and no foot sinks below it."""
    p = clips["walk"].positions
    ankles = p[:, [J["AnkleLeft"], J["AnkleRight"]], 1] - FLOOR_Y
    assert (ankles.min(axis=1) < 0.12).all()
    assert (p[:, :, 1] > FLOOR_Y - 0.02).all()


@pytest.mark.parametrize("name", DEV_CLIPS)
def test_the_subject_faces_the_sensor(clips, name):
    """The chest normal (left - right shoulder) x (spine up) points at the sensor (-z) within 30 deg (placement also weighs the hips, which turn further in kick): its
    circular mean over the clip, or the first frame's for a clip that turns round (mean resultant < 0.3)."""
    p = clips[name].positions
    left = p[:, J["ShoulderLeft"]] - p[:, J["ShoulderRight"]]
    up = p[:, J["SpineShoulder"]] - p[:, J["SpineBase"]]
    normal = np.cross(left, up)[:, [0, 2]]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    mean = normal.mean(axis=0)
    facing = mean if np.linalg.norm(mean) >= 0.3 else normal[0]
    angle = np.degrees(np.arccos(-facing[1] / np.linalg.norm(facing)))
    assert angle < 30.0, angle
    if name == "walk":
        assert (normal[:, 1] < -0.9).all()


@pytest.mark.parametrize("name", DEV_CLIPS)
def test_the_subject_stands_in_the_kinect_range(clips, name):
    """Mean SpineBase is on the optical axis 2.5 m away and every joint lies 0.5-4.5 m in front."""
    p = clips[name].positions
    np.testing.assert_allclose(p[:, J["SpineBase"]].mean(axis=0)[[0, 2]], [0.0, 2.5], atol=1e-9)
    assert (p[:, :, 2] > 0.5).all() and (p[:, :, 2] < 4.5).all()


def test_walk_contacts_alternate_without_a_flight_phase(clips):
    """Walking: each foot has stance and swing, and in every frame at least one foot is down."""
    c = clips["walk"].contacts
    assert c is not None and c.shape == (len(clips["walk"]), 2)
    assert c.any(axis=0).all() and (~c).any(axis=0).all()
    assert c.any(axis=1).all()


def test_resampling_at_the_clip_rate_reproduces_the_clip_frames(clips):
    """dance_a is 60 Hz: read at 60 Hz frame 2k equals the 30 Hz read's frame k, and times step 1/30 s."""
    fast = read_deepmimic("dance_a", rate_hz=60.0)
    slow = clips["dance_a"]
    assert np.allclose(np.diff(slow.times), 1 / 30)
    n = len(slow)

    def distances(p):  # placement-free: every inter-joint distance of every frame
        return np.linalg.norm(p[:, :, None] - p[:, None, :], axis=-1)

    np.testing.assert_allclose(distances(fast.positions[: 2 * n : 2]), distances(slow.positions), atol=1e-6)
    np.testing.assert_array_equal(fast.contacts[: 2 * n : 2, :].shape, slow.contacts.shape)


def test_read_recording_resolves_clip_names():
    a = read_recording("deepmimic:punch")
    b = read_recording("punch")
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.extras["loop"] == "none" and abs(a.rate_hz - 30.0) < 1e-6


def test_an_unknown_clip_lists_the_installed_ones():
    with pytest.raises(RecordingError, match="walk.*|.*walk") as err:
        deepmimic_clip("moonwalk")
    assert "kick" in err.value.what and "dance_a" in err.value.what


@pytest.mark.parametrize(
    ("content", "where", "what"),
    [
        ('{"Loop": "wrap", "Frames": [[0.03, 1, 2]]}', "frame 0", "expected 44 numbers"),
        ('{"Loop": "wrap", "Frames": [FRAME, FRAME_NAN]}', "frame 1", "NaN"),
        ('{"Loop": "wrap", "Frames": [FRAME, FRAME_TEXT]}', "frame 1", "not a number"),
        ('{"Loop": "wrap", "Frames": [FRAME_ZERO_DT, FRAME]}', "frame 0", "duration"),
        ('{"Loop": "wrap", "Frames": [FRAME, FRAME_ZERO_QUAT]}', "frame 1", "quaternion"),
        ('{"Loop": "wrap",\n "Frames": [1, 2', "line 2", "not JSON"),
        ('{"Loop": "wrap"}', "file", '"Frames"'),
    ],
)
def test_broken_clips_name_the_frame_and_the_fault(tmp_path, content, where, what):
    good = json.loads(deepmimic_clip("walk").read_text())["Frames"][0]
    nan, text, zero_dt, zero_q = list(good), list(good), list(good), list(good)
    nan[10] = float("nan")
    text[3] = "x"
    zero_dt[0] = 0.0
    zero_q[8:12] = [0.0, 0.0, 0.0, 0.0]
    for key, frame in (("FRAME_ZERO_QUAT", zero_q), ("FRAME_ZERO_DT", zero_dt), ("FRAME_NAN", nan), ("FRAME_TEXT", text), ("FRAME", good)):
        content = content.replace(key, json.dumps(frame).replace("NaN", "NaN"))
    path = tmp_path / "clip.txt"
    path.write_text(content)
    with pytest.raises(RecordingError) as err:
        read_recording(path)
    assert err.value.path == str(path) and err.value.where == where and what in err.value.what


def test_a_cyclic_clip_walked_three_cycles_on_keeps_walking_without_a_jump(clips):
    """deepmimic:walk:cycles=3: three times the frames (less the two shared ones), the person travels
    three times as far, no frame-to-frame jump of the body at the seams beyond the clip's own, and
    each cycle's poses are the first cycle's (every inter-joint distance equal, the gait repeats)."""
    one = clips["walk"]
    three = read_recording("deepmimic:walk:cycles=3")
    bare = read_recording("walk:cycles=3")  # as bare 'walk' works (mimic imitate walk:cycles=3 was refused)
    np.testing.assert_array_equal(bare.positions, three.positions)
    n = len(one)
    assert len(three) == 3 * (n - 1) + 1 and three.extras["cycles"] == 3
    base1, base3 = one.positions[:, J["SpineBase"]], three.positions[:, J["SpineBase"]]
    step1 = np.linalg.norm(np.diff(base1, axis=0), axis=1)
    step3 = np.linalg.norm(np.diff(base3, axis=0), axis=1)
    assert step3.max() <= step1.max() + 1e-6, "a jump where one cycle joins the next"
    travel1 = np.linalg.norm((base1[-1] - base1[0])[[0, 2]])
    assert np.linalg.norm((base3[-1] - base3[0])[[0, 2]]) == pytest.approx(3 * travel1, rel=0.02)
    starts = base3[:: n - 1]  # the cycle starts lie on one straight line: shifted, not turned (the clip's pelvis
    offsets = np.diff(starts[:, [0, 2]], axis=0)  # ends 0.12 rad turned; carried on, the walk bent by that a cycle)
    np.testing.assert_allclose(offsets, np.broadcast_to(offsets[0], offsets.shape), atol=1e-3)  # 1 mm: resampling, above

    def distances(p):
        return np.linalg.norm(p[:, :, None] - p[:, None, :], axis=-1)

    # a cycle's last frame is the next one's first (the clip's own last pose differs from its first by
    # up to 0.24 rad in a joint: DeepMimic's playback jumps there too); to 1 mm: the rounded frame
    # times (0.033332 s) shift the 30 Hz samples by 0.05 ms a cycle
    for k in range(3):
        np.testing.assert_allclose(distances(three.positions[k * (n - 1): (k + 1) * (n - 1)]),
                                   distances(one.positions[: n - 1]), atol=1e-3)
    np.testing.assert_allclose(distances(three.positions[-1:]), distances(one.positions[-1:]), atol=1e-3)
    assert three.contacts is not None and three.contacts.any(axis=1).all()


@pytest.mark.parametrize("name, what", [("deepmimic:kick:cycles=2", "needs a cyclic clip"),
                                        ("deepmimic:walk:cycles=0", "cycles=N with N >= 1"),
                                        ("deepmimic:walk:loops=2", "cycles=N with N >= 1")])
def test_cycles_of_a_clip_that_is_no_cycle_or_a_bad_option_are_refused(name, what):
    with pytest.raises(RecordingError, match=what):
        read_recording(name)


def test_a_binary_file_named_like_a_clip_is_refused_naming_the_byte(tmp_path):
    """It raised UnicodeDecodeError inside capture-replay's request, which then never answered."""
    for name in ("x.txt", "x.json"):
        path = tmp_path / name
        path.write_bytes(b"\x89\xff\xfe binary")
        with pytest.raises(RecordingError) as err:
            read_recording(path)
        assert err.value.path == str(path) and err.value.where == "byte 0" and "not UTF-8" in err.value.what
