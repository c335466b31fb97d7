"""A scripted imitation run log for the run-report tests: known modes, latencies, errors, falls, similarity.

Timeline (frame = motion loop, 30 Hz): 0-99 double (30-39 with the legs held because the person
is down, which is no mode switch); 100-109 double with the legs held by the filter; 110 -> right
support (robot lifts its left foot at 115); 200 -> double (left foot down at 203); 240-279
walking; 280-299 double; the robot is fallen in frames 285-290. Targets of frames 60-62 are lost (3 seq numbers skipped). Before frame 0 the controller holds for HOLDS periods: commands
and states whose origin is their own stamp (no capture frame). Everything a test checks is in ``Truth``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from services.capture_replay.readers import read_recording
from services.evaluation.similarity import LINKS
from shared.messages import (
    FootContacts, Header, JointCommand, JointTargets, LocomotionCommand, Pose, RobotState, SimilarityReport, SkeletonFrame,
    SupportMode,
)
from shared.recording import RecordingWriter
from shared.robots.nao import NAO_JOINTS, NaoKinematics, stand_pose

T0 = 1_700_000_000.0
RATE_HZ = 30.0
N = 300
LAT = {"targets": 0.004, "command": 0.0055, "command_repeat": 0.020, "state_early": 0.0075, "state": 0.030, "similarity": 0.009}
TARGET_OUTLIER = (10, 0.040)  # frame, capture->targets latency [s]
DROPPED = (60, 61, 62)
FALL = (285, 290)
SPIKES = {"RShoulderPitch": (50, 0.4), "LHipPitch": (112, 0.5), "RHipRoll": (150, 0.3), "LKneePitch": (250, 1.0)}
OFFSET = 0.01  # robot - human everywhere else [rad]
WBF = {"D": 0.96, "S": 0.94, "W": 0.90, "*": 0.93}
LLF = {"D": 0.99, "S": 0.985, "W": 0.95, "*": 0.97}
FOOT_HALF = (0.05, 0.03)  # sole rectangle half-size x, y [m]
HOLDS = 5  # commands and states before the first frame, descending from no capture frame


def scripted_mode(i: int) -> str:
    if 110 <= i < 200:
        return "right"
    if 240 <= i < 280:
        return "walking"
    return "double"


def truth_phase(i: int) -> str:
    """The Table 1 phase the report should give frame i."""
    if 100 <= i < 115 or 200 <= i < 203:
        return "*"
    return {"double": "D", "right": "S", "walking": "W"}[scripted_mode(i)]


def robot_contacts(i: int) -> tuple[bool, bool]:
    if 115 <= i < 203:
        return False, True
    if 240 <= i < 280:
        return (i % 10) < 5, (i % 10) >= 3
    return True, True


@dataclass
class Truth:
    frames: list[int] = field(default_factory=list)  # frames with targets
    human: dict[int, np.ndarray] = field(default_factory=dict)  # frame -> 26 angles
    robot: dict[int, np.ndarray] = field(default_factory=dict)  # frame -> 26 angles of the last state
    wbf: dict[int, float] = field(default_factory=dict)
    llf: dict[int, float] = field(default_factory=dict)
    wbf_links: dict[int, np.ndarray] = field(default_factory=dict)
    states: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (com xy, polygon) per state


def _header(schema: str, seq: int, stamp: float, origin: float, source: str) -> Header:
    return Header(schema_name=schema, version=1, seq=seq, stamp_s=stamp, origin_stamp_s=origin, source=source)


def _foot_rect(centre: np.ndarray) -> np.ndarray:
    hx, hy = FOOT_HALF
    return centre[:2] + np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])


def human_angles(i: int) -> np.ndarray:
    stand = np.array([stand_pose()[n] for n in NAO_JOINTS])
    q = stand + 0.2 * np.sin(2 * np.pi * i / 60.0 + np.arange(len(NAO_JOINTS)))
    q[NAO_JOINTS.index("RHipYawPitch")] = q[NAO_JOINTS.index("LHipYawPitch")]
    return q


def synth_run(path: str | Path, *, human_contacts: str = "scripted", similarity: bool = True,
              restart_at: int | None = None) -> Truth:
    """Write the scripted run to ``path``; human_contacts "scripted" (left foot up 105-197), "always_down" or
    "none" (a recording without FSR contacts: no capture/contacts topic). restart_at: frame indices count
    from 0 again at this frame (a looped replay's second pass), everything else as scripted."""
    truth = Truth()
    clip = read_recording("deepmimic:walk")
    kin = NaoKinematics()
    mode_seq = walk_seq = 0
    seq_state = seq_cmd = seq_sim = 0
    with RecordingWriter(path) as w:
        stand = np.array([stand_pose()[n] for n in NAO_JOINTS])
        stand_com = kin.compute(stand, base_pos=np.array([0.0, 0.0, 0.32])).com_world
        for k in range(HOLDS):  # before the first frame: the controller holds, descending from nothing
            stamp = T0 - 0.5 + 0.01 * k
            w.write("nao/command", JointCommand(
                header=_header(JointCommand.SCHEMA, seq_cmd, stamp, stamp, "balance-control/0"), robot="nao",
                names=NAO_JOINTS, positions=tuple(stand.tolist())))
            seq_cmd += 1
            poly = np.concatenate([_foot_rect(np.array([0.0, 0.05])), _foot_rect(np.array([0.0, -0.05]))])
            truth.states.append((stand_com[:2].copy(), poly))
            w.write("nao/state", RobotState(
                header=_header(RobotState.SCHEMA, seq_state, stamp + 0.002, stamp, "simulation-nao/0"), robot="nao",
                sim_time_s=0.01 * k, names=NAO_JOINTS, positions=tuple(stand.tolist()), velocities=(0.0,) * len(NAO_JOINTS),
                base=Pose(position=(0.0, 0.0, 0.32), quaternion=(1.0, 0.0, 0.0, 0.0)), com_world=tuple(stand_com.tolist()),
                support_polygon_world=tuple(poly.ravel().tolist()), contact_left=True, contact_right=True))
            seq_state += 1
        for i in range(N):
            origin = T0 + i / RATE_HZ
            fi = i if restart_at is None or i < restart_at else i - restart_at  # the frame index messages carry
            pts = clip.positions[i % len(clip.positions)]
            made = origin if restart_at is None else origin + 1e-4  # capture-replay stamps a frame ~0.1 ms after its origin
            w.write("capture/skeleton", SkeletonFrame(
                header=_header(SkeletonFrame.SCHEMA, i, made, origin, "capture-replay/0"), body_id=1, frame_index=fi,
                positions_camera=tuple(pts.ravel().tolist()), tracking=("tracked",) * 25))
            lifted = human_contacts == "scripted" and 105 <= i < 198
            if human_contacts != "none":
                w.write("capture/contacts", FootContacts(
                    header=_header(FootContacts.SCHEMA, i, origin, origin, "capture-replay/0"), frame_index=fi,
                    left=not lifted, right=True))
            mode = scripted_mode(i)
            previous = scripted_mode(i - 1) if i else "double"
            if i == 0 or mode != previous or i % 30 == 0:
                w.write("nao/mode", SupportMode(
                    header=_header(SupportMode.SCHEMA, mode_seq, origin + 0.003, origin, "motion-mapping/0"), frame_index=fi,
                    mode=mode, previous=previous, changed=mode != previous, reason=f"scripted {mode}"))
                mode_seq += 1
            if i == 240:
                w.write("nao/walk", LocomotionCommand(
                    header=_header(LocomotionCommand.SCHEMA, walk_seq, origin + 0.003, origin, "motion-mapping/0"),
                    frame_index=fi, dx_m=0.3, dy_m=0.0, dtheta_rad=0.0))
                walk_seq += 1
            q_h = human_angles(i)
            q_r = q_h + OFFSET
            for joint, (frame, spike) in SPIKES.items():
                if frame == i:
                    q_r[NAO_JOINTS.index(joint)] = q_h[NAO_JOINTS.index(joint)] + spike
            if i in DROPPED:
                continue  # the targets (and everything after them) of this frame are lost
            truth.frames.append(i)
            truth.human[i], truth.robot[i] = q_h, q_r
            lat = TARGET_OUTLIER[1] if i == TARGET_OUTLIER[0] else LAT["targets"]
            held = ("left_leg: filter",) if 100 <= i < 110 else ()
            if 30 <= i < 40:  # motion-mapping holds the legs: the person is down (no mode switch)
                held = (f"legs: {JointTargets.LEGS_DOWN}: pelvis at 20% of the leg length above the feet (< 60%)",)
            w.write("nao/targets", JointTargets(
                header=_header(JointTargets.SCHEMA, i, origin + lat, origin, "motion-mapping/0"), frame_index=fi,
                names=NAO_JOINTS, positions=tuple(q_h.tolist()), held_chains=held))
            for key in ("command", "command_repeat"):
                w.write("nao/command", JointCommand(
                    header=_header(JointCommand.SCHEMA, seq_cmd, origin + LAT[key], origin, "balance-control/0"),
                    robot="nao", names=NAO_JOINTS, positions=tuple(q_r.tolist())))
                seq_cmd += 1
            cl, cr = robot_contacts(i)
            fallen = FALL[0] <= i <= FALL[1]
            base = np.array([0.3 * max(0, min(i, 280) - 240) / 40.0, 0.0, 0.32])
            for key, q in (("state_early", q_h - 0.05), ("state", q_r)):
                pose = kin.compute(q, base_pos=base)
                feet = [_foot_rect(pose.key_points[f]) for f, on in (("l_foot", cl), ("r_foot", cr)) if on]
                poly = np.zeros((0, 2)) if fallen or not feet else np.concatenate(feet)
                truth.states.append((pose.com_world[:2].copy(), poly))
                w.write("nao/state", RobotState(
                    header=_header(RobotState.SCHEMA, seq_state, origin + LAT[key], origin, "simulation-nao/0"), robot="nao",
                    sim_time_s=i / RATE_HZ + LAT[key], names=NAO_JOINTS, positions=tuple(q.tolist()),
                    velocities=(0.0,) * len(NAO_JOINTS), base=Pose(position=tuple(base), quaternion=(1.0, 0.0, 0.0, 0.0)),
                    com_world=tuple(pose.com_world.tolist()), support_polygon_world=tuple(poly.ravel().tolist()),
                    contact_left=cl, contact_right=cr, fallen=fallen))
                seq_state += 1
            if not similarity:
                continue
            phase = truth_phase(i)
            wbf = WBF[phase] + 0.005 * np.sin(i / 7.0)
            llf = LLF[phase] + 0.003 * np.cos(i / 5.0)
            links = wbf + 0.01 * (np.arange(10) - 4.5) / 4.5
            truth.wbf[i], truth.llf[i], truth.wbf_links[i] = wbf, llf, links
            w.write("nao/similarity", SimilarityReport(
                header=_header(SimilarityReport.SCHEMA, seq_sim, origin + LAT["similarity"], origin, "evaluation/0"),
                frame_index=fi, against="state", mode=mode, wbf=wbf, llf=llf,
                wbf_links=dict(zip(LINKS, links.tolist())), llf_links=dict(zip(LINKS, [llf] * 10))))
            seq_sim += 1
            if i % 2 == 0:
                w.write("nao/similarity", SimilarityReport(
                    header=_header(SimilarityReport.SCHEMA, seq_sim, origin + LAT["similarity"], origin, "evaluation/0"),
                    frame_index=fi, against="targets", mode=mode, wbf=0.99, llf=0.995))
                seq_sim += 1
    return truth
