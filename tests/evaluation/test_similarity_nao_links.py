"""The NAO skeleton of nao_links against the NAO model's own key points (shared.robots.nao.NaoKinematics)."""

from __future__ import annotations

import numpy as np
import pytest

from services.evaluation.nao_links import NaoSkeleton, nao_joint_limits
from shared.skeleton import JOINT_INDEX as J

nao = pytest.importorskip("shared.robots.nao")


def test_skeleton_joints_sit_on_the_models_key_points_and_the_elbow_15mm_off_its_anchor():
    """Shoulders, hips, knees, ankles, neck equal NaoKinematics' sites; the elbow is ElbowOffsetY (15 mm)
    from the l_elbow/r_elbow site, and the forearm vector equals the site-to-site wrist - elbow vector."""
    kin = nao.NaoKinematics()
    sk = NaoSkeleton(kin.model)
    limits = nao_joint_limits(kin.model)
    rng = np.random.default_rng(8)
    pairs = {"ShoulderLeft": "l_shoulder", "ShoulderRight": "r_shoulder", "HipLeft": "l_hip", "HipRight": "r_hip",
             "KneeLeft": "l_knee", "KneeRight": "r_knee", "AnkleLeft": "l_ankle", "AnkleRight": "r_ankle", "Neck": "neck"}
    for _ in range(10):
        q = {n: rng.uniform(*limits[n]) for n in nao.NAO_JOINTS if n not in ("RHipYawPitch", "LHand", "RHand")}
        q["RHipYawPitch"] = q["LHipYawPitch"]
        pts = sk.pose(q)
        key = kin.compute(q, base_pos=kin.model.qpos0[:3]).key_points  # NaoSkeleton leaves the base at qpos0
        for ours, theirs in pairs.items():
            assert np.allclose(pts[J[ours]], key[theirs], atol=1e-9), ours
        for side, s in (("Left", "l"), ("Right", "r")):
            assert np.linalg.norm(pts[J["Elbow" + side]] - key[s + "_elbow"]) == pytest.approx(0.015, abs=1e-9)
            assert np.allclose(pts[J["Wrist" + side]] - pts[J["Elbow" + side]], key[s + "_wrist"] - key[s + "_elbow"], atol=1e-9)
