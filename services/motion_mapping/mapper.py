"""The motion mapper: one skeleton frame (or a whole recording) -> NAO joint targets, held chains, mode, locomotion.

Per frame: the arm/leg angles (GA-LVVJ, or seed 1's Euler mapping), head, wrist yaw and hands;
chains whose points are missing, not tracked or not finite keep their last targets (reported in
``held``); the mode switch's filter may keep the legs (``legs_filtered``); the locomotion loop
reports a step at each loop start. Targets are always finite: before a chain was ever seen it
sits at seed 2's initial posture (ShoulderPitch = pi/2, all else 0, inside the joint limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from services.motion_mapping import euler, ga_lvvj, head_hands, upper_frame
from services.motion_mapping.circle_limits import CircleLimits
from services.motion_mapping.locomotion import LocomotionLoop, LocomotionStep
from services.motion_mapping.mode_switch import ModeChange, ModeSwitch, ModeSwitchSettings, SupportMode
from services.motion_mapping.torso import POINT_INDEX as _TILT_PTS, torso_tilt
from shared.skeleton import JOINT_INDEX, N_JOINTS, HandState, SkeletonSequence, TrackingState

METHODS = ("ga_lvvj", "euler")
#: every target the mapper produces, in this order
TARGET_JOINTS: tuple[str, ...] = ga_lvvj.JOINTS + ("HeadYaw", "HeadPitch", "LWristYaw", "RWristYaw", "LHand", "RHand")
_T = {n: i for i, n in enumerate(TARGET_JOINTS)}
#: chain -> (target joints, Kinect points it reads)
CHAINS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "left_arm": (ga_lvvj.ARM_L, ga_lvvj.CHAINS["left_arm"][1]),
    "right_arm": (ga_lvvj.ARM_R, ga_lvvj.CHAINS["right_arm"][1]),
    "left_leg": (ga_lvvj.LEG_L, ga_lvvj.CHAINS["left_leg"][1]),
    "right_leg": (ga_lvvj.LEG_R, ga_lvvj.CHAINS["right_leg"][1]),
    "head": (("HeadYaw", "HeadPitch"), ("SpineMid", "SpineShoulder", "ShoulderLeft", "ShoulderRight", "Neck", "Head")),
    "left_wrist": (("LWristYaw",), ("ShoulderLeft", "ElbowLeft", "WristLeft", "HandLeft", "ThumbLeft")),
    "right_wrist": (("RWristYaw",), ("ShoulderRight", "ElbowRight", "WristRight", "HandRight", "ThumbRight")),
}
CHAIN_NAMES = tuple(CHAINS)
_CHAIN_COLS = [np.array([_T[j] for j in CHAINS[c][0]]) for c in CHAIN_NAMES]
_CHAIN_PTS = np.zeros((len(CHAINS), N_JOINTS), dtype=bool)
_CHAIN_MASK = np.zeros((len(CHAINS), len(TARGET_JOINTS)), dtype=bool)
for _i, _c in enumerate(CHAIN_NAMES):
    _CHAIN_PTS[_i, [JOINT_INDEX[p] for p in CHAINS[_c][1]]] = True
    _CHAIN_MASK[_i, _CHAIN_COLS[_i]] = True
_LEG_COLS = np.array([_T[j] for j in ga_lvvj.LEG_L + ga_lvvj.LEG_R])
_EULER_COLS = np.array([_T[j] for j in euler.JOINTS])
#: GA-LVVJ angles computed on the full circle (atan2 over 2π), limited by CircleLimits, not a clip
CIRCLE_JOINTS = ("LShoulderPitch", "LElbowYaw", "RShoulderPitch", "RElbowYaw", "LHipRoll", "RHipRoll")
_CIRCLE_COLS = np.array([_T[j] for j in CIRCLE_JOINTS])
_MODE_PTS = np.array([JOINT_INDEX[p] for p in ("SpineBase", "HipLeft", "HipRight", "FootLeft", "FootRight")])
_UPRIGHT_PTS = np.array([JOINT_INDEX[p] for p in ("SpineBase", "HipLeft", "HipRight", "KneeLeft", "KneeRight", "AnkleLeft",
                                                   "AnkleRight", "FootLeft", "FootRight")])
#: chains read in upper_frame's blended frame, and the lower-torso points that frame then needs too
_REFRAMED = ("left_arm", "right_arm", "head")
_LOWER_TORSO_PTS = [JOINT_INDEX[p] for p in ("SpineBase", "SpineMid", "HipLeft", "HipRight")]


@dataclass(frozen=True)
class MapperSettings:
    """Attributes:
    method: "ga_lvvj" (seed 2) or "euler" (seed 1).
    min_tracking: the least TrackingState a point needs to be used (INFERRED by default).
    up: the vertical in the skeleton's frame (Kinect camera: y).
    upper_frame_blend: GA-LVVJ only: the frame the arms and the head are read in, this far from the
        person's lower torso (0) to the upper torso (1, seed 2's GA-LVVJ); see upper_frame. 1 makes
        the arms follow the chest (best LLF), 0 the pelvis the NAO's rigid torso follows (arm
        directions as seen from the ground: best WBF). Below 1 the arm and head chains also need
        SpineBase and both hips tracked.
    """

    method: str = "ga_lvvj"
    min_tracking: int = int(TrackingState.INFERRED)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    ga: ga_lvvj.GaLvvjSettings = ga_lvvj.GaLvvjSettings()
    mode: ModeSwitchSettings = field(default_factory=ModeSwitchSettings)
    upper_frame_blend: float = 1.0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown mapping method {self.method!r}; valid: {', '.join(METHODS)}")
        if not 0.0 <= self.upper_frame_blend <= 1.0:
            raise ValueError(f"upper_frame_blend must lie in [0, 1], got {self.upper_frame_blend}")
        if self.method != "ga_lvvj" and self.upper_frame_blend != 1.0:
            raise ValueError("upper_frame_blend applies to the GA-LVVJ mapping only (the Euler mapping reads every "
                             "link in the hip-line frame already)")


class FrameTargets(NamedTuple):
    """What the mapper says for one frame.

    Attributes:
        angles: NAOqi name -> target [rad] (LHand/RHand: 0 closed .. 1 open), ``TARGET_JOINTS``, finite.
        held: chains (``CHAIN_NAMES``) kept at their last targets: a point missing or not tracked.
        neglected: joints whose mapped value was out of seed 1's Table 1 range and so not sent (Euler).
        legs_filtered: why the legs kept their last targets (filter strategy, walking), "" if imitated.
        mode: support mode after this frame.
        change: the mode change made at this frame, with its reason, or None.
        locomotion: the locomotion step when a locomotion loop started at this frame, else None.
        torso_tilt: the person's lower-torso (roll, pitch) relative to gravity [rad] (torso.torso_tilt;
            the last one while its points are not tracked; None before any).
    """

    angles: dict[str, float]
    held: tuple[str, ...]
    neglected: tuple[str, ...]
    legs_filtered: str
    mode: SupportMode
    change: ModeChange | None
    locomotion: LocomotionStep | None
    torso_tilt: tuple[float, float] | None = None

    @property
    def walk(self) -> LocomotionStep | None:
        """The locomotion command to send: this loop's step when it starts or continues the walking
        mode (seed 2 §4.3); a step that meets the thresholds in a mode that may not walk is not one."""
        step = self.locomotion
        return step if step is not None and step.walk and self.mode == SupportMode.WALKING else None


class SequenceTargets(NamedTuple):
    """A whole recording mapped (the batch path).

    Attributes:
        joints: ``TARGET_JOINTS``; angles: (T, J) targets [rad]; held: (T, len(CHAIN_NAMES)) bool;
        neglected: (T, J) bool; legs_enabled: (T,) bool; modes: T SupportModes;
        changes: (frame, ModeChange) pairs; steps: (frame, LocomotionStep) pairs;
        torso_tilt: (T, 2) lower-torso (roll, pitch) [rad], NaN before the first tracked one.
    """

    joints: tuple[str, ...]
    angles: np.ndarray
    held: np.ndarray
    neglected: np.ndarray
    legs_enabled: np.ndarray
    modes: list
    changes: list
    steps: list
    torso_tilt: np.ndarray | None = None


def initial_posture(limits: dict[str, tuple[float, float]]) -> np.ndarray:
    """Seed 2's initial posture (ShoulderPitch = pi/2, others 0, hands open) inside ``limits``, ``TARGET_JOINTS`` order."""
    q = np.array([math.pi / 2 if n.endswith("ShoulderPitch") else 1.0 if n.endswith("Hand") else 0.0 for n in TARGET_JOINTS])
    lo = np.array([limits.get(n, (-np.inf, np.inf))[0] for n in TARGET_JOINTS])
    hi = np.array([limits.get(n, (-np.inf, np.inf))[1] for n in TARGET_JOINTS])
    return np.clip(q, lo, hi)


class MotionMapper:
    """Stateful mapper: ``step`` one frame at a time, or ``map_sequence`` a recording (fresh state)."""

    def __init__(self, limits: dict[str, tuple[float, float]], settings: MapperSettings = MapperSettings()) -> None:
        self.settings = settings
        self.limits = dict(limits)
        self._lohi = ga_lvvj.limits_array(self.limits)
        self._lo = np.array([self.limits.get(n, (-np.inf, np.inf))[0] for n in TARGET_JOINTS])
        self._hi = np.array([self.limits.get(n, (-np.inf, np.inf))[1] for n in TARGET_JOINTS])
        # GA-LVVJ's circular angles are left unclipped by _raw and limited in _advance (with memory)
        self._lo_raw, self._hi_raw = self._lo.copy(), self._hi.copy()
        self._circle = None
        if settings.method == "ga_lvvj":
            self._lo_raw[_CIRCLE_COLS], self._hi_raw[_CIRCLE_COLS] = -np.inf, np.inf
            self._circle = CircleLimits(self._lo[_CIRCLE_COLS], self._hi[_CIRCLE_COLS])
        self._lohi_raw = (self._lo_raw[:14], self._hi_raw[:14])
        self._blend = settings.upper_frame_blend
        up = np.asarray(settings.up, dtype=float)
        self._up_unit = tuple((up / np.linalg.norm(up)).tolist())
        self._chain_pts = _CHAIN_PTS.copy()
        if self._blend != 1.0:
            for name in _REFRAMED:
                self._chain_pts[CHAIN_NAMES.index(name), _LOWER_TORSO_PTS] = True
        self.reset()

    def reset(self) -> None:
        self._last = initial_posture(self.limits)
        if self._circle is not None:
            self._circle.reset()
        self._modes = ModeSwitch(self.settings.mode)
        self._loco = LocomotionLoop(self.settings.mode.locomotion)
        self._tilt: tuple[float, float] | None = None

    # -- raw angles, before holding -------------------------------------------------------------
    def _raw(self, positions: np.ndarray, face: np.ndarray | None) -> np.ndarray:
        """(..., J) mapped targets (hands NaN: set from hand states) for (..., 25, 3) points."""
        lead = positions.shape[:-2]
        out = np.full(lead + (len(TARGET_JOINTS),), np.nan)
        upper = upper_frame.reframe_upper(positions, self._blend)  # the points arms and head are read from
        if self.settings.method == "ga_lvvj":
            if positions.ndim == 2:
                out[:14] = ga_lvvj.ga_lvvj_frame(positions, self._lohi_raw, self.settings.ga, upper)
            else:
                out[..., :14] = ga_lvvj.ga_lvvj(positions, self._lohi_raw, self.settings.ga, upper)
        else:
            out[..., _EULER_COLS] = euler.euler_angles(positions, self.settings.up)
        out[..., _T["HeadYaw"]], out[..., _T["HeadPitch"]] = head_hands.head_angles(upper, face)
        out[..., _T["LWristYaw"]], out[..., _T["RWristYaw"]] = head_hands.wrist_yaw(positions)
        if self.settings.method == "euler":
            keep = np.ones(len(TARGET_JOINTS), dtype=bool)
            keep[_EULER_COLS] = False
            np.clip(out, np.where(keep, self._lo, -np.inf), np.where(keep, self._hi, np.inf), out=out)
        else:
            np.clip(out, self._lo_raw, self._hi_raw, out=out)
        return out

    def _raw_frame(self, positions: np.ndarray, face: np.ndarray | None) -> np.ndarray:
        """``_raw`` of one frame, on Python floats where it can (the streaming path)."""
        if self.settings.method != "ga_lvvj" or face is not None:
            return self._raw(positions, face)
        P = positions.tolist()
        if self._blend != 1.0:
            A = upper_frame.reframe_upper_frame(P, self._blend)
            row = ga_lvvj.ga_lvvj_frame(P, self._lohi_raw, self.settings.ga, A)
            pitch = head_hands.head_pitch_wrist_yaw_frame(A)[0]
            # the wrists from the real points: A's arms are only moved (same yaw), but NaN when the
            # lower torso is degenerate, which must not hold the wrists (their chain has no hip points)
            _, lw, rw = head_hands.head_pitch_wrist_yaw_frame(P)
        else:
            row = ga_lvvj.ga_lvvj_frame(P, self._lohi_raw, self.settings.ga)
            pitch, lw, rw = head_hands.head_pitch_wrist_yaw_frame(P)
        return np.clip(np.array(row + [0.0, pitch, lw, rw, np.nan, np.nan]), self._lo_raw, self._hi_raw)

    def _valid(self, positions: np.ndarray, tracking: np.ndarray | None) -> np.ndarray:
        """(..., 25) bool: the point may be used."""
        ok = np.isfinite(positions).all(axis=-1)
        if tracking is not None:
            ok &= np.asarray(tracking) >= self.settings.min_tracking
        return ok

    def _pelvis_ratio(self, positions: np.ndarray, point_ok: np.ndarray) -> float | None:
        """SpineBase's height above the lower foot over the mean leg length (hip -> knee -> ankle), None
        while a point it needs is not tracked (ModeSwitchSettings.down_ratio). On Python floats: it runs
        every frame, and numpy's per-call overhead made it ~45 µs."""
        if not point_ok[_UPRIGHT_PTS].all():
            return None
        p = positions[_UPRIGHT_PTS].tolist()  # SpineBase, HipL, HipR, KneeL, KneeR, AnkleL, AnkleR, FootL, FootR
        length = 0.5 * (math.dist(p[1], p[3]) + math.dist(p[3], p[5]) + math.dist(p[2], p[4]) + math.dist(p[4], p[6]))
        if length <= 0:
            return None
        ux, uy, uz = self._up_unit
        height = [x * ux + y * uy + z * uz for x, y, z in (p[0], p[7], p[8])]
        return (height[0] - min(height[1], height[2])) / length

    # -- the sequential part, shared by both paths -----------------------------------------------
    def _advance(self, raw, point_ok, positions, time_s, hands, contacts) -> FrameTargets:
        bad_pt = ~point_ok
        chain_ok = ~((self._chain_pts & bad_pt).any(axis=1) | (_CHAIN_MASK & np.isnan(raw)).any(axis=1))
        fresh = _CHAIN_MASK[chain_ok].any(axis=0)
        if self._circle is not None:  # held chains are neither limited nor remembered (NaN)
            raw = raw.copy()
            circ = np.where(fresh[_CIRCLE_COLS], raw[_CIRCLE_COLS], np.nan)
            raw[_CIRCLE_COLS] = self._circle(circ.tolist())
        row = np.where(fresh, raw, self._last)
        held = [name for name, ok in zip(CHAIN_NAMES, chain_ok.tolist()) if not ok]
        neglected: tuple[str, ...] = ()
        if self.settings.method == "euler":
            bad = ~euler.in_table1(raw[_EULER_COLS]) & fresh[_EULER_COLS]
            row[_EULER_COLS[bad]] = self._last[_EULER_COLS[bad]]
            neglected = tuple(np.array(euler.JOINTS)[bad])
        for key, state in zip(("LHand", "RHand"), hands):
            row[_T[key]] = head_hands.hand_value(int(state), float(self._last[_T[key]]))
        step = None
        if point_ok[_MODE_PTS].all():
            step = self._loco.step(positions, time_s)
            up = np.asarray(self.settings.up, dtype=float)
            h = float(np.dot(positions[JOINT_INDEX["FootLeft"]] - positions[JOINT_INDEX["FootRight"]], up))
            upd = self._modes.update(h, self._loco.feet_moved(positions), step, contacts, self._pelvis_ratio(positions, point_ok))
            mode, change, legs_ok, legs_why = upd
        else:
            mode, change, legs_ok, legs_why = self._modes.mode, None, False, "feet or hips not tracked"
        if not legs_ok:
            row[_LEG_COLS] = self._last[_LEG_COLS]
        self._last = row
        if point_ok[_TILT_PTS].all():
            self._tilt = torso_tilt(positions, self.settings.up) or self._tilt
        angles = dict(zip(TARGET_JOINTS, row.tolist()))
        return FrameTargets(angles, tuple(held), neglected, "" if legs_ok else legs_why, mode, change, step,
                            self._tilt)

    def step(
        self,
        positions: np.ndarray,
        time_s: float,
        tracking: np.ndarray | None = None,
        hands: tuple[int, int] = (HandState.UNKNOWN, HandState.UNKNOWN),
        contacts: tuple[bool, bool] | None = None,
        face_wxyz: np.ndarray | None = None,
    ) -> FrameTargets:
        """Map one frame: (25, 3) camera-frame points [m], stamp [s], (25,) TrackingStates,
        (left, right) HandStates, optional FSR (left, right) contacts and face quaternion (w, x, y, z).

        Raises:
            ValueError: when ``positions`` is not (25, 3).
        """
        positions = np.asarray(positions, dtype=float)
        if positions.shape != (N_JOINTS, 3):
            raise ValueError(f"positions must be (25, 3) Kinect points, got {positions.shape}")
        ok = self._valid(positions, tracking)
        clean = np.where(ok[:, None], positions, 0.0)
        return self._advance(self._raw_frame(clean, face_wxyz), ok, clean, time_s, hands, contacts)

    def map_sequence(self, seq: SkeletonSequence, face_wxyz: np.ndarray | None = None) -> SequenceTargets:
        """Map a whole recording (vectorised angles, then the sequential hold/mode/locomotion pass)."""
        self.reset()
        ok = self._valid(seq.positions, seq.tracking)
        face = face_wxyz if face_wxyz is not None else seq.extras.get("face_wxyz")
        raw = self._raw(seq.positions, face)
        n = len(seq)
        angles = np.empty((n, len(TARGET_JOINTS)))
        held = np.zeros((n, len(CHAIN_NAMES)), dtype=bool)
        neglected = np.zeros((n, len(TARGET_JOINTS)), dtype=bool)
        legs = np.zeros(n, dtype=bool)
        modes, changes, steps = [], [], []
        tilt = np.full((n, 2), np.nan)
        for t in range(n):
            contacts = None if seq.contacts is None else (bool(seq.contacts[t, 0]), bool(seq.contacts[t, 1]))
            r = self._advance(raw[t], ok[t], seq.positions[t], float(seq.times[t]),
                              (seq.hand_left[t], seq.hand_right[t]), contacts)
            angles[t] = self._last
            held[t] = [c in r.held for c in CHAIN_NAMES]
            neglected[t] = [j in r.neglected for j in TARGET_JOINTS]
            legs[t] = not r.legs_filtered
            modes.append(r.mode)
            if r.torso_tilt is not None:
                tilt[t] = r.torso_tilt
            if r.change is not None:
                changes.append((t, r.change))
            if r.locomotion is not None:
                steps.append((t, r.locomotion))
        return SequenceTargets(TARGET_JOINTS, angles, held, neglected, legs, modes, changes, steps, tilt)
