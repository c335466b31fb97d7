"""Touch-down rules of the support machine (single -> double), on hand-made snapshots: the lowering
ends on the MEASURED foot (the model's foot reaches the ground first on the sagging robot), and the
CoM is held over the stance sole while the free foot is placed and lowered."""

from __future__ import annotations

import numpy as np

from services.balance_control.support import FootPose, Mode, polygon_from_points
from services.balance_control.transitions import Phase, Snapshot, SupportMachine, TransitionSettings

HALF = np.array([[0.08, 0.025], [0.08, -0.025], [-0.08, -0.025], [-0.08, 0.025]])  # sole corners about its centre [m]
CENTRES = {"left": np.array([0.0, 0.05]), "right": np.array([0.0, -0.05])}


def snapshot(free_z: float, com_y: float, measured: dict[str, float] | None, free: str = "left") -> Snapshot:
    feet = {s: FootPose(np.array([*CENTRES[s], free_z if s == free else 0.0]), np.eye(3)) for s in CENTRES}

    def polygon(sides: tuple[str, ...]):
        return polygon_from_points(np.vstack([CENTRES[s] + HALF for s in sides]))

    return Snapshot(np.array([0.0, com_y, 0.26]), feet, polygon, measured)


def lowering_machine() -> SupportMachine:
    """A machine on the right foot, lowering the left one (stance width 0.1 m: the landing place is where it is)."""
    m = SupportMachine(TransitionSettings(), 0.01)
    m.phase, m.side = Phase.LOWER, "right"
    return m


def test_lowering_goes_on_until_the_measured_foot_touches_although_the_model_foot_is_down() -> None:
    m = lowering_machine()
    plan = m.update(Mode.DOUBLE, snapshot(0.0, -0.05, {"left": 0.004, "right": 0.0}))
    assert plan.phase == Phase.LOWER, "ended on the model's foot height while the measured foot is 4 mm up"
    assert plan.swing is not None and plan.swing.position[2] < 0.0, "the foot is not pressed on toward the ground"
    assert plan.swing.max_speed <= TransitionSettings().touch_speed + 1e-12, "the last millimetres are not slow"
    plan = m.update(Mode.DOUBLE, snapshot(-0.002, -0.05, {"left": 0.0002, "right": 0.0}))
    assert plan.phase == Phase.DOUBLE and m.mode == Mode.DOUBLE


def test_lowering_ends_on_the_model_height_without_a_measured_pose_and_never_presses_beyond_press_max() -> None:
    s = TransitionSettings()
    m = lowering_machine()
    assert m.update(Mode.DOUBLE, snapshot(0.0002, -0.05, None)).phase == Phase.DOUBLE
    m = lowering_machine()
    assert m.update(Mode.DOUBLE, snapshot(0.003, -0.05, None)).phase == Phase.LOWER
    m = lowering_machine()  # a measured foot that never reports touching: the press stops at press_max_m
    assert m.update(Mode.DOUBLE, snapshot(-s.press_max_m - 1e-4, -0.05, {"left": 0.01, "right": 0.0})).phase == Phase.DOUBLE


def test_the_com_is_held_over_the_stance_sole_while_the_free_foot_is_placed_and_lowered() -> None:
    s = TransitionSettings()
    m = lowering_machine()
    m.phase = Phase.FLATTEN
    # the free foot is away from its landing place: FLATTEN
    snap = snapshot(0.02, -0.035, {"left": 0.02, "right": 0.0})
    snap = snap._replace(feet={**snap.feet, "left": FootPose(np.array([0.03, 0.05, 0.02]), np.eye(3))})
    for phase, sn in ((Phase.FLATTEN, snap), (Phase.LOWER, snapshot(0.01, -0.035, {"left": 0.01, "right": 0.0}))):
        plan = m.update(Mode.DOUBLE, sn)
        assert plan.phase == phase
        assert plan.com_target is not None and np.allclose(plan.com_target, CENTRES["right"], atol=1e-9)
        assert plan.com_weight == s.place_com_weight
