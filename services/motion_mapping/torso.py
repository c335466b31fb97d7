"""The person's torso tilt: roll and pitch of the lower torso relative to gravity, yaw free.

Joint targets alone leave the robot's floating base open (the balancer and the ground decide it),
so a person leaning 35 degrees (the kick and dance_a clips' median lower-torso tilt is 24-25
degrees, up to 94 in kick; walk 6, punch 6) was imitated by an upright NAO: every link judged in
the ground frame (WBF) was off by the lean. The mapper therefore also sends the lean, and the
balance QP tracks it as a weighted task on the torso's angular velocity.

Frame: the lower torso's frame of ``services.evaluation.similarity.lower_torso_frames`` (X
forward, Y left, Z = SpineBase -> SpineMid), which is also the NAO torso frame the evaluation
poses (NaoSkeleton). With R the frame's axes in any right-handed world frame whose z is ``up``
and R = Rz(yaw) Ry(pitch) Rx(roll) (NAO's and MuJoCo's x forward, y left, z up convention):

    pitch = asin(-X . up)        > 0: leaning forward
    roll  = atan2(Y . up, Z . up) > 0: leaning to the right

Both depend only on the axes' components along ``up``, so the world frame's yaw (the camera's
heading) drops out. The lean is the skeleton's own: the Kinect frame is level (y up, see
capture_replay.readers.placement), and the walk clip's lower torso stands within 7 degrees of
vertical.
"""

from __future__ import annotations

import math

import numpy as np

from shared.skeleton import JOINT_INDEX as J

POINTS = ("SpineBase", "SpineMid", "HipLeft", "HipRight")
"""The skeleton points the tilt is computed from."""
POINT_INDEX = np.array([J[p] for p in POINTS])


def torso_tilt(positions, up=(0.0, 1.0, 0.0)) -> tuple[float, float] | None:
    """(roll, pitch) [rad] of the lower torso of one (25, 3) skeleton frame, or None when the
    points are degenerate (SpineBase on SpineMid, or the hip line along the spine)."""
    p = np.asarray(positions, dtype=float)
    z = p[J["SpineMid"]] - p[J["SpineBase"]]
    left = p[J["HipLeft"]] - p[J["HipRight"]]
    x = np.cross(left, z)
    nz, nx = float(np.linalg.norm(z)), float(np.linalg.norm(x))
    if not (nz > 1e-6 and nx > 1e-6 * nz) or not (np.isfinite(nz) and np.isfinite(nx)):
        return None
    z, x = z / nz, x / nx
    y = np.cross(z, x)
    u = np.asarray(up, dtype=float)
    u = u / np.linalg.norm(u)
    pitch = math.asin(max(-1.0, min(1.0, -float(x @ u))))
    roll = math.atan2(float(y @ u), float(z @ u))
    return roll, pitch
