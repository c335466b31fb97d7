"""GA-LVVJ against the NAO's own kinematics, the paper's arccos/sign-rule equations, and its mirror rule.

How the test skeleton is built (``services.evaluation.nao_links``): the NAO is posed at random
joint angles, its joint anchors give shoulder, hip, knee, ankle; the elbow is put on the
ElbowYaw axis (NAO's 15 mm ElbowOffsetY is a robot detail a person's skeleton lacks) and the
forearm vector is the robot's. HipYawPitch stays 0 (GA-LVVJ maps no hip yaw). The points are
then seen by a Kinect: turned into the camera frame, the person turned about the vertical and
placed 1.5-3 m away.

Singular or unreachable poses, kept out of the exactness draw and tested on their own:
  * ElbowRoll near 0 (|e| < 0.1 rad): the forearm plane, hence ElbowYaw, is undefined.
  * KneePitch < 0.1 rad: eq. 23 returns |k| (the plane 17-18-19 vanishes at 0; NAO allows -5.3 deg).
  * |HipPitch| > 1.4 rad: the thigh nears the lower-torso normal, HipRoll is undefined.
  * ElbowYaw > pi/2 (left; < -pi/2 right): eq. 13's third case maps it to yaw - 2 pi (then clamped).
  * |ShoulderRoll| near pi/2: pitch undefined; outside NAO's limits, so never drawn.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.evaluation.nao_links import NaoSkeleton, nao_joint_limits, to_camera
from services.motion_mapping.ga_lvvj import JOINTS, GaLvvjSettings, ga_lvvj, ga_lvvj_frame, limits_array
from shared.skeleton import JOINT_INDEX as J
from shared.skeleton import KINECT_JOINTS


@pytest.fixture(scope="module")
def nao():
    return NaoSkeleton.default()


@pytest.fixture(scope="module")
def limits(nao):
    return nao_joint_limits(nao.model)


def regular_pose(rng, limits) -> dict[str, float]:
    """A random pose within the limits, away from the singular poses listed above."""
    q = {n: rng.uniform(*limits[n]) for n in JOINTS}
    q["LElbowRoll"] = rng.uniform(limits["LElbowRoll"][0], -0.1)
    q["RElbowRoll"] = rng.uniform(0.1, limits["RElbowRoll"][1])
    q["LElbowYaw"] = rng.uniform(limits["LElbowYaw"][0], math.pi / 2 - 0.01)
    q["RElbowYaw"] = rng.uniform(-math.pi / 2 + 0.01, limits["RElbowYaw"][1])
    for s in "LR":
        q[s + "KneePitch"] = rng.uniform(0.1, limits[s + "KneePitch"][1])
        q[s + "HipPitch"] = rng.uniform(max(-1.4, limits[s + "HipPitch"][0]), min(1.4, limits[s + "HipPitch"][1]))
    return q


def seen_by_kinect(nao, q, rng) -> np.ndarray:
    return to_camera(nao.pose(q), yaw=rng.uniform(-math.pi, math.pi), offset=(rng.uniform(-1, 1), 0.8, rng.uniform(1.5, 3)))


def test_ga_lvvj_recovers_the_angles_that_posed_the_nao(nao, limits):
    """On 300 random regular poses GA-LVVJ returns the generating angles to <= 1e-6 rad, streaming and batch."""
    rng = np.random.default_rng(7)
    poses = [regular_pose(rng, limits) for _ in range(300)]
    skeletons = np.stack([seen_by_kinect(nao, q, rng) for q in poses])
    truth = np.array([[q[n] for n in JOINTS] for q in poses])
    lohi = limits_array(limits)
    stream = np.array([ga_lvvj_frame(p, lohi) for p in skeletons])
    batch = ga_lvvj(skeletons, lohi)
    assert np.abs(stream - truth).max() <= 1e-6
    assert np.abs(batch - truth).max() <= 1e-6


def test_elbow_yaw_past_half_pi_takes_eq13_wrap_and_then_the_lower_limit(nao, limits):
    """Left ElbowYaw in (pi/2, limit] comes out as yaw - 2 pi (unclamped) and at the lower limit (clamped)."""
    rng = np.random.default_rng(3)
    q = regular_pose(rng, limits)
    q["LElbowYaw"], q["RElbowYaw"] = 1.9, -1.9
    p = seen_by_kinect(nao, q, rng)
    raw = ga_lvvj_frame(p)
    assert raw[JOINTS.index("LElbowYaw")] == pytest.approx(1.9 - 2 * math.pi, abs=1e-9)
    assert raw[JOINTS.index("RElbowYaw")] == pytest.approx(-1.9 + 2 * math.pi, abs=1e-9)
    clamped = ga_lvvj_frame(p, limits_array(limits))
    assert clamped[JOINTS.index("LElbowYaw")] == limits["LElbowYaw"][0]
    unwrapped = ga_lvvj_frame(p, settings=GaLvvjSettings(elbow_yaw_wrap=False))
    assert unwrapped[JOINTS.index("LElbowYaw")] == pytest.approx(1.9, abs=1e-9)


def test_a_hyperextended_knee_maps_to_its_magnitude(nao, limits):
    """Eq. 23 is an unsigned angle: KneePitch -0.08 rad (allowed by NAO) maps to +0.08 rad."""
    rng = np.random.default_rng(4)
    q = regular_pose(rng, limits)
    q["LKneePitch"] = -0.08
    out = ga_lvvj_frame(seen_by_kinect(nao, q, rng))
    assert out[JOINTS.index("LKneePitch")] == pytest.approx(0.08, abs=1e-9)


def test_angles_beyond_a_limit_get_the_limit(nao, limits):
    """A skeleton with the left arm raised sideways past NAO's ShoulderRoll limit maps to that limit."""
    rng = np.random.default_rng(5)
    q = regular_pose(rng, limits)
    p = seen_by_kinect(nao, q, rng)
    # put the left upper arm straight out sideways (roll = pi/2 > 1.326 limit), keeping its length
    sh, el = p[J["ShoulderLeft"]], p[J["ElbowLeft"]]
    side = p[J["ShoulderLeft"]] - p[J["SpineShoulder"]]
    p[J["ElbowLeft"]] = sh + np.linalg.norm(el - sh) * side / np.linalg.norm(side)
    p[J["WristLeft"]] = p[J["ElbowLeft"]] + np.array([0.0, 0.05, 0.0])
    out = ga_lvvj_frame(p, limits_array(limits))
    assert out[JOINTS.index("LShoulderRoll")] == limits["LShoulderRoll"][1]


# --- an independent reference: the paper's equations as printed (arccos + sign rules) -----------
def _acos(a, b):
    return math.acos(max(-1.0, min(1.0, float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))))))


def paper_left(P):
    """Eqs. 1-23 for the left side, literally (eq. 4 measured from N125, as its text defines)."""
    p0, p1, p2, p5, p6, p7, p17, p18, p19 = (P[J[n]] for n in (
        "SpineBase", "SpineMid", "SpineShoulder", "ShoulderLeft", "ElbowLeft", "WristLeft", "HipLeft", "KneeLeft", "AnkleLeft"))
    v12, v25, v56, v65, v67 = p2 - p1, p5 - p2, p6 - p5, p5 - p6, p7 - p6
    n256 = np.cross(v25, v65)  # eq. 1
    n125 = np.cross(v25, v12)  # eq. 2
    r_lut = np.cross(v12, n125)  # eq. 3
    printed_eq4 = _acos(v12, np.cross(r_lut, v56))
    lsp_abs = math.pi - printed_eq4
    lsp = -lsp_abs if _acos(v56, v12) <= math.pi / 2 else lsp_abs  # eqs. 5-6
    lsr = math.pi / 2 - _acos(v56, r_lut)  # eq. 7
    r_lua = np.cross(v65, n256)  # eq. 9
    ley_abs = _acos(n256, np.cross(v65, v67))  # eq. 10
    t1, t2 = _acos(v67, n256), _acos(v67, r_lua)  # eqs. 11-12
    ley = -ley_abs if t1 <= math.pi / 2 else (ley_abs if t2 > math.pi / 2 else ley_abs - 2 * math.pi)  # eq. 13
    ler = -(math.pi - _acos(v67, v65))  # eq. 14, NAO's sign
    v0_17, v01, v17_18, v18_19, v18_17 = p17 - p0, p1 - p0, p18 - p17, p19 - p18, p17 - p18
    n0117 = np.cross(v0_17, v01)  # eq. 15
    r_llt = np.cross(v01, n0117)  # eq. 16
    lhr_abs = _acos(r_llt, np.cross(n0117, v17_18))  # eq. 17
    lhr = lhr_abs if _acos(v17_18, r_llt) <= math.pi / 2 else -lhr_abs  # eqs. 18-19
    lhp = -math.pi / 2 + _acos(v17_18, n0117)  # eq. 20
    lkp = math.pi - _acos(v18_19, v18_17)  # eq. 23
    return [lsp, lsr, ley, ler, lhr, lhp, lkp], printed_eq4


def human_like(rng) -> np.ndarray:
    """A loose, noisy standing skeleton in the camera frame (not built from the NAO)."""
    base = np.zeros((25, 3))
    pts = {
        "SpineBase": (0, 0.9, 2.5), "SpineMid": (0, 1.2, 2.5), "SpineShoulder": (0, 1.45, 2.5), "Neck": (0, 1.55, 2.5),
        "Head": (0, 1.7, 2.5), "ShoulderLeft": (-0.18, 1.42, 2.5), "ShoulderRight": (0.18, 1.42, 2.5),
        "HipLeft": (-0.1, 0.88, 2.5), "HipRight": (0.1, 0.88, 2.5),
    }
    for k, v in pts.items():
        base[J[k]] = v
    base += rng.normal(0, 0.02, base.shape)
    for side, sgn in (("Left", -1), ("Right", 1)):
        d = lambda: rng.normal(0, 1, 3)  # noqa: E731
        u = d(); u /= np.linalg.norm(u)
        base[J["Elbow" + side]] = base[J["Shoulder" + side]] + 0.28 * u
        f = d(); f /= np.linalg.norm(f)
        base[J["Wrist" + side]] = base[J["Elbow" + side]] + 0.25 * f
        t = np.array([sgn * rng.uniform(-0.3, 0.3), -1, rng.uniform(-0.8, 0.5)]); t /= np.linalg.norm(t)
        base[J["Knee" + side]] = base[J["Hip" + side]] + 0.42 * t
        s = t + rng.normal(0, 0.5, 3); s /= np.linalg.norm(s)
        base[J["Ankle" + side]] = base[J["Knee" + side]] + 0.4 * s
    return base


def test_atan2_form_equals_the_papers_arccos_and_sign_rule_equations():
    """On 500 random human-like skeletons the left angles equal eqs. 1-23 computed literally (to 1e-7)."""
    rng = np.random.default_rng(11)
    cols = [JOINTS.index(n) for n in ("LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LHipRoll", "LHipPitch", "LKneePitch")]
    for _ in range(500):
        P = human_like(rng)
        ours = np.array(ga_lvvj_frame(P))[cols]
        ref, printed = paper_left(P)
        assert np.abs(ours - np.array(ref)).max() < 1e-7
        # eq. 4 as printed measures from -N125: it is pi minus the pitch magnitude
        assert printed == pytest.approx(math.pi - abs(ours[0]), abs=1e-7)


def test_right_side_is_the_mirror_of_the_left():
    """Mirroring a skeleton (swap left/right names, reflect x) swaps the sides with NAO's sign rule."""
    rng = np.random.default_rng(12)
    swap = [J[n.replace("Left", "#").replace("Right", "Left").replace("#", "Right")] for n in KINECT_JOINTS]
    flip = {"ShoulderPitch": 1, "ShoulderRoll": -1, "ElbowYaw": -1, "ElbowRoll": -1, "HipRoll": -1, "HipPitch": 1, "KneePitch": 1}
    P = np.stack([human_like(rng) for _ in range(200)])
    mirrored = P[:, swap] * np.array([-1.0, 1.0, 1.0])
    a, b = ga_lvvj(P, settings=GaLvvjSettings(elbow_yaw_wrap=False)), ga_lvvj(mirrored, settings=GaLvvjSettings(elbow_yaw_wrap=False))
    for i, n in enumerate(JOINTS):
        other = JOINTS.index(("R" if n[0] == "L" else "L") + n[1:])
        diff = np.angle(np.exp(1j * (b[:, other] - flip[n[1:]] * a[:, i])))  # yaw may differ by 2 pi at the cut
        assert np.abs(diff).max() < 1e-9, n


def test_batch_accepts_any_leading_shape_and_equals_streaming():
    """ga_lvvj on (2, 3, 25, 3) gives (2, 3, 14), each equal to ga_lvvj_frame of that frame."""
    rng = np.random.default_rng(13)
    P = np.stack([human_like(rng) for _ in range(6)]).reshape(2, 3, 25, 3)
    out = ga_lvvj(P)
    assert out.shape == (2, 3, 14)
    for i in range(2):
        for j in range(3):
            assert np.allclose(out[i, j], ga_lvvj_frame(P[i, j]), atol=1e-12)


def test_batch_rejects_a_wrong_shape():
    """ga_lvvj refuses (10, 20, 3) arrays with a message naming the expected shape."""
    with pytest.raises(ValueError, match=r"\(\.\.\., 25, 3\)"):
        ga_lvvj(np.zeros((10, 20, 3)))


def test_fold_hip_keeps_a_high_forward_kick_forward_and_changes_nothing_below_horizontal(nao, limits):
    """Thigh 20 deg above horizontal, forward: the seed's eqs. give |HipRoll| ~ pi (clamped sideways);
    fold_hip gives HipRoll ~ 0 and HipPitch at its forward limit. Regular poses map the same either way."""
    rng = np.random.default_rng(14)
    q = regular_pose(rng, limits)
    p = seen_by_kinect(nao, q, rng)
    folded = ga_lvvj_frame(p, settings=GaLvvjSettings(fold_hip=True))
    assert np.allclose(folded, ga_lvvj_frame(p), atol=1e-12)
    # lift the left thigh to 20 deg above the lower torso's horizontal, straight forward
    fwd = np.cross(p[J["HipLeft"]] - p[J["HipRight"]], p[J["SpineMid"]] - p[J["SpineBase"]])
    up = p[J["SpineMid"]] - p[J["SpineBase"]]
    fwd, up = fwd / np.linalg.norm(fwd), up / np.linalg.norm(up)
    thigh = 0.1 * (math.cos(0.35) * fwd + math.sin(0.35) * up)
    p[J["KneeLeft"]] = p[J["HipLeft"]] + thigh
    p[J["AnkleLeft"]] = p[J["KneeLeft"]] - 0.1 * up
    lohi = limits_array(limits)
    seed = ga_lvvj_frame(p, lohi)
    fold = ga_lvvj_frame(p, lohi, GaLvvjSettings(fold_hip=True))
    roll, pitch = JOINTS.index("LHipRoll"), JOINTS.index("LHipPitch")
    assert abs(ga_lvvj_frame(p)[roll]) == pytest.approx(math.pi, abs=1e-9)
    assert fold[roll] == pytest.approx(0.0, abs=1e-9) and fold[pitch] == limits["LHipPitch"][0]
    assert seed[roll] in limits["LHipRoll"]
