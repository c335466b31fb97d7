"""In-process imitation benchmark: clip -> Kinect noise -> MotionMapper -> BalanceController -> MuJoCo, QP vs bypass.

    MUJOCO_GL=osmesa .venv/bin/python scripts/bench_imitation_inprocess.py [--clips walk kick punch dance_a]
        [--passes 3] [--seed 0] [--solver osqp] [--no-bypass] [--tilt on|off|both] [--upper-frame-blend B]
        [--heading-window-s W] [--speed S] [--json out.json]

Clips are DeepMimic names, ``walk:cycles=4`` included (capture_replay.readers.deepmimic, Cycles).
Walk commands reach the controller as balance-control passes them: cut to the planner's limits
(BalanceController.walk_pieces) and queued (BalanceController.queue_walk). Per clip it prints what
the commands compose to (footsteps.compose) and where the QP run's robot ended (torso x, y, yaw and
the feet's midpoint and heading in the world), and how far the feet are from where the commands
end when composed from the feet's stance at the first walk's start (the stand pose's feet are not
exactly at the origin heading 0: 0.008 rad off makes 4 cm over a 4.9 m walk): a walk outlasts the
clip, so give it a ``--tail-s`` long enough (``--clips walk:cycles=4 --passes 1 --tail-s 115``).

The same chain as ``mimic imitate`` (capture-replay -> motion-mapping -> balance-control ->
simulation -> evaluation) in one process and lockstep, so a run is deterministic and much faster
than the bus: each DeepMimic clip (30 Hz) is noised (6 mm jitter, 0.5 % leaping errors, the noise
model's default drop-outs), replayed ``--passes`` times back to back (the mapper restarts at each
pass, as the mapping service does when frame indices restart), mapped frame by frame with the
recording's FSR contacts, and balanced every 10 ms; the robot stands ``--settle-s`` before the
clip and the run goes on ``--tail-s`` after it. The bypass baseline sends the mapped targets to
the simulator directly. ``--speed S`` replays the clip as ``mimic replay --speed S`` does: its
frames come 1/S as far apart (0.5: the person moves at half speed; the mapper's 1 s locomotion loop
then sees half the travel).

Per capture frame the robot's answer is its state just before the next frame (the evaluation's
alignment rule): WBF/LLF (services/evaluation/similarity.py) of the noised skeleton against
NaoSkeleton.pose(measured joints, measured torso orientation); "map" is the mapped targets with the
person's lower-torso orientation (mapping only, no physics: similarity.align_lower_torso; "upright"
in the attribution lines: posed with an upright torso, as this bench did before). Phases by the mapper's mode: D double, S single (left/right),
W walking. Mode switches: the mapper's changes on the noised stream; "false" ones have no change
(same previous -> new) within +-3 frames on the clean stream. "robot" counts the controller's
single-support entries; "robot walking": share of the judged frames the gait generator was walking,
"not walking": WBF/LLF over the other frames (the robot imitating). Per clip
the walk commands the mapper sent (|dx, dy|, |ω|) and the robot's walks: steps planned and
walked, how many were stopped early (BalanceSettings.walk_stop) and how many were still under way
when the run ended (those count the steps begun and the time walked), the gait's planned and final
length [s], the share of frames the robot walks while the mapper is not in walking mode, and per
end of a mapper walking run the frames the robot went on walking (json: gaits, robot_walk_not_W_frac,
walk_lag_frames). CoM margin: the physical CoM's distance inside the physical support
polygon [m] (negative: outside) and the QP model's, outside walking (a ZMP gait moves the CoM
outside the stance foot on purpose). Attribution lines: the QP run's frames grouped by the mapper's
phase and the robot's activity (imitating: balancer phase double/single; transition: shift, lift,
flatten, lower; walking), each with mapping only, Theta_S and the robot. "qp" (json only): Theta_S posed in the QP model's torso
orientation, to split the loss between the QP and the servos. Stance lines (json: stance_gap): per mapper
phase, the median (and p90) gap between the stance the mapped leg targets imply (the left foot relative
to the right, BalanceController.target_stance: dx, dy in the right sole's level frame, dyaw) and the
robot's in physics, raw and clamped to one step's limits (what a step could close). QP p50/p99: solve time per control period
[ms] (noisy: the machine is shared). Rows "map", "map@v", "map@qpv" under each clip's runs: per
phase the mapping alone, and the mapped targets followed at the vendor's maximum joint speeds and
at the QP's bounds (services/evaluation/speed_limit.py: no balance, no lag, no look-ahead), judged
like the mapping alone: what the NAO's joint speeds leave of the mapping.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from functools import reduce
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "osmesa")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from services.balance_control.controller import BalanceController, BalanceSettings, MeasuredState  # noqa: E402
from services.balance_control.footsteps import WalkCommand, compose  # noqa: E402
from services.balance_control.qp import QpSettings  # noqa: E402
from services.balance_control.support import support_sides  # noqa: E402
from services.balance_control.transitions import flat  # noqa: E402
from services.capture_replay.noise import NoiseSettings, apply_noise  # noqa: E402
from services.capture_replay.readers import read_recording  # noqa: E402
from services.evaluation.nao_links import NaoSkeleton, to_camera  # noqa: E402
from services.evaluation.similarity import align_lower_torso, similarity  # noqa: E402
from services.evaluation.speed_limit import follow_nao  # noqa: E402
from services.motion_mapping.mapper import MapperSettings, MotionMapper  # noqa: E402
from services.motion_mapping.locomotion import LocomotionSettings  # noqa: E402
from services.motion_mapping.mode_switch import ModeSwitchSettings, SupportMode  # noqa: E402
from services.simulation.physics import Simulator  # noqa: E402
from services.simulation.support import signed_distance_inside  # noqa: E402
from shared.robots.nao import NAO_JOINTS, joint_limits, stand_pose  # noqa: E402

PERIOD_S = 0.01
MODE_NAMES = {SupportMode.DOUBLE: "double", SupportMode.SINGLE_LEFT: "left", SupportMode.SINGLE_RIGHT: "right",
              SupportMode.WALKING: "walking"}
PHASE = {"double": "D", "left": "S", "right": "S", "walking": "W"}


def map_stream(seq, passes: int, mapper_settings: MapperSettings = MapperSettings()):
    """Map `passes` replays of a sequence frame by frame; per emission: time [s], positions, targets, mode, change,
    walk, torso tilt (roll, pitch) [rad] or None."""
    mapper = MotionMapper(joint_limits(), mapper_settings)
    span = float(seq.times[-1] - seq.times[0]) + float(np.median(np.diff(seq.times)))
    rows = []
    for p in range(passes):
        mapper.reset()
        for k in range(len(seq)):
            t = p * span + float(seq.times[k] - seq.times[0])
            contacts = None if seq.contacts is None else (bool(seq.contacts[k, 0]), bool(seq.contacts[k, 1]))
            out = mapper.step(seq.positions[k], t, tracking=seq.tracking[k],
                              hands=(seq.hand_left[k], seq.hand_right[k]), contacts=contacts)
            change = None if out.change is None else (MODE_NAMES[out.change.previous], MODE_NAMES[out.mode])
            step = out.walk  # the service's rule: a walk command only when the mapper walks
            walk = WalkCommand(step.dx_m, step.dy_m, step.omega_rad) if step is not None else None
            rows.append((t, seq.positions[k], out.angles, MODE_NAMES[out.mode], change, walk, out.torso_tilt))
    return rows


def speed_limited(rows, qp_vmax: np.ndarray) -> dict[str, np.ndarray]:
    """The mapped targets as joints with only speed limits follow them (services/evaluation/speed_limit.py),
    one row per emission in NAO_JOINTS order: at the vendor's maximum speeds ("vmax") and at the QP's
    bounds ("qpv": ``qp_vmax``, WholeBodyQp.vmax)."""
    times = np.array([r[0] for r in rows])
    targets = np.array([[r[2].get(n, np.nan) for n in NAO_JOINTS] for r in rows])
    start = np.array([stand_pose()[n] for n in NAO_JOINTS])
    return {"vmax": follow_nao(times, targets, start), "qpv": follow_nao(times, targets, start, qp_vmax)}


def false_switches(noisy_rows, clean_rows, window: int = 3) -> int:
    clean = [(i, r[4]) for i, r in enumerate(clean_rows) if r[4] is not None]
    bad = 0
    for i, r in enumerate(noisy_rows):
        if r[4] is not None and not any(abs(i - j) <= window and c == r[4] for j, c in clean):
            bad += 1
    return bad


def run_clip(rows, bypass: bool, settings: BalanceSettings, settle_s: float, tail_s: float, tilt: bool = True) -> dict:
    """Run the loop over the mapped emissions; returns per-frame similarity and per-period diagnostics.
    tilt: send the person's torso tilt to the controller (JointTargets.torso_tilt); False: as a sender
    of JointTargets version 1 (no torso task)."""
    sim = Simulator("nao")
    ctrl = BalanceController(settings)
    skel = NaoSkeleton.default()
    n_periods = int(round((settle_s + rows[-1][0] + tail_s) / PERIOD_S))
    frame_t = np.array([settle_s + r[0] for r in rows])
    nxt = 0  # next emission to deliver
    targets, mode, lean = None, "double", None
    walks: list[WalkCommand] = []  # planner-sized walks that arrived since the last period
    frames: list[dict] = []
    solve_ms, qp_margin, phys_margin, robot_modes = [], [], [], []
    fell_at = None
    walk_start = None  # the measured stance the first walk began from: the commands compose from there
    followed = speed_limited(rows, ctrl.qp.vmax)
    gaits: list[dict] = []  # each walk the robot started: planned steps, steps kept, stopped early, length [s]
    pending_eval = None  # index of the frame whose answer is the state before the next emission
    t0 = time.perf_counter()
    for k in range(n_periods):
        t = k * PERIOD_S
        if nxt < len(rows) and t + 1e-9 >= frame_t[nxt]:
            # the robot's answer to the previous frame: its state now, before this frame's command
            if pending_eval is not None:
                frames.append(_evaluate(rows[pending_eval], sim.snapshot(), skel, None if bypass else ctrl,
                                        {k: f[pending_eval] for k, f in followed.items()}))
            while nxt < len(rows) and t + 1e-9 >= frame_t[nxt]:
                _, _, targets, mode, _, w, lean = rows[nxt]
                lean = lean if tilt else None
                if w is not None and not bypass:
                    walks.extend(ctrl.walk_pieces(w))  # balance-control's rule
                pending_eval = nxt
                nxt += 1
        snap = sim.snapshot()
        if bypass:
            if targets is not None:
                names = [j for j in targets if j != "RHipYawPitch"]
                sim.command(names, [targets[j] for j in names])
        else:
            measured = MeasuredState(dict(zip(snap.names, snap.positions)), snap.base_position, snap.base_quaternion)
            gait_before = ctrl.gait
            for piece in walks:
                ctrl.queue_walk(piece)
            walks = []
            out = ctrl.step(targets, mode, None, measured, torso_tilt=lean)
            g = ctrl.gait
            if g is not None and g is not gait_before:
                gaits.append({"planned_steps": len(g.steps), "planned_s": g.length * PERIOD_S, "gait": g, "periods": 0})
                if walk_start is None:
                    walk_start = ctrl.walk_started_from
            if g is not None and gaits[-1]["gait"] is g:
                gaits[-1]["periods"] += 1
            sim.command(out.names, out.positions, out.velocities)
            d = out.diagnostics
            solve_ms.append(1e3 * d.solve_time_s)
            if d.phase != "walk":  # the QP model's CoM inside the feet it stands on (a shift's target polygon is smaller)
                on = support_sides(ctrl.machine.mode)
                qp_margin.append(ctrl.feet.polygon(ctrl.qp.data, on).distance_inside(ctrl.qp.com()))
            robot_modes.append(d.mode)
        sim.step(PERIOD_S)
        after = sim.snapshot()
        walking = not bypass and ctrl.gait is not None
        if len(after.support_polygon_world) >= 3 and not walking:
            phys_margin.append(signed_distance_inside(after.support_polygon_world, after.com_world))
        if after.fallen:
            fell_at = after.sim_time_s
            break
    if pending_eval is not None and fell_at is None:
        frames.append(_evaluate(rows[pending_eval], sim.snapshot(), skel, None if bypass else ctrl,
                                {k: f[pending_eval] for k, f in followed.items()}))
    singles = sum(1 for a, b in zip(robot_modes, robot_modes[1:]) if b in ("left", "right") and a != b)
    for w in gaits:
        g, ran = w.pop("gait"), w.pop("periods")
        ran = min(ran, g.length)  # a walk still under way when the run ends counts what it walked
        swings = g.swing_side[:ran]
        w.update(steps=sum(1 for i, s in enumerate(swings) if s is not None and (i == 0 or swings[i - 1] != s)),
                 stopped=g.stopped_at is not None, length_s=ran * PERIOD_S,
                 cut_off=g.stopped_at is None and ran < g.length)
    end = sim.snapshot()
    w, x, y, z = end.base_quaternion
    feet = 0.5 * (sim.data.site("l_foot").xpos + sim.data.site("r_foot").xpos)
    yaws = [math.atan2(m[3], m[0]) for m in (sim.data.site("l_foot").xmat, sim.data.site("r_foot").xmat)]
    feet_yaw = yaws[0] + 0.5 * math.atan2(math.sin(yaws[1] - yaws[0]), math.cos(yaws[1] - yaws[0]))
    return {"gaits": gaits, "frames": frames, "fell_at_s": fell_at, "n_frames": len(rows), "solve_ms": solve_ms,
            "qp_margin": qp_margin, "phys_margin": phys_margin, "robot_singles": singles,
            "end_torso": [float(end.base_position[0]), float(end.base_position[1]),
                          math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))],
            "end_feet": [float(feet[0]), float(feet[1]), feet_yaw], "wall_s": time.perf_counter() - t0,
            "walk_start": None if walk_start is None else list(walk_start)}


def _evaluate(row, snap, skel: NaoSkeleton, ctrl: BalanceController | None, followed: dict[str, np.ndarray]) -> dict:
    """Similarity of the robot's answer (measured joints and torso orientation), of the mapped targets
    (lower torso aligned, and upright), of the speed-limited followers of the targets (aligned) and,
    with the QP, of the stable pose Theta_S in the QP model's torso orientation."""
    _, human, targets, mode, _, _, _ = row
    angles = dict(zip(snap.names, snap.positions.tolist()))
    robot = to_camera(skel.pose(angles, base_wxyz=snap.base_quaternion))
    mapped = to_camera(skel.pose(targets))
    s, m, mu = similarity(human, robot), similarity(human, align_lower_torso(mapped, human)), similarity(human, mapped)
    out = {"phase": PHASE[mode], "wbf": float(s.wbf), "llf": float(s.llf), "map_wbf": float(m.wbf), "map_llf": float(m.llf),
           "mapup_wbf": float(mu.wbf), "mapup_llf": float(mu.llf),
           "wbf_links": s.wbf_links.tolist(), "map_wbf_links": m.wbf_links.tolist(),
           "llf_links": s.llf_links.tolist(), "map_llf_links": m.llf_links.tolist()}
    for key, q in followed.items():
        fs = similarity(human, align_lower_torso(to_camera(skel.pose(dict(zip(NAO_JOINTS, q.tolist())))), human))
        out.update({f"{key}_wbf": float(fs.wbf), f"{key}_llf": float(fs.llf)})
    if ctrl is not None:
        stable = dict(zip(NAO_JOINTS, ctrl.stable_pose.tolist()))
        q = to_camera(skel.pose(stable, base_wxyz=ctrl.qp.data.qpos[3:7].copy()))
        st = similarity(human, q)
        out.update(qp_wbf=float(st.wbf), qp_llf=float(st.llf), robot_phase=ctrl.machine.phase.value if ctrl.gait is None else "walk")
        # the feet: the targets' stance (left foot relative to the right, BalanceController.target_stance)
        # unclamped and within a step's limits, and the robot's in physics
        out.update(stance_targets=list(ctrl.target_stance("left", clamp=False)), stance_step=list(ctrl.target_stance("left")),
                   stance_robot=_physical_stance(ctrl, snap))
    return out


def _physical_stance(ctrl: BalanceController, snap) -> list[float]:
    """The robot's left foot relative to its right one in physics (forward kinematics of the measured
    joints and torso pose): [dx, dy] [m] in the right sole's level frame and dyaw [rad]."""
    model = ctrl.model
    data = _FK.setdefault(id(model), mujoco.MjData(model))
    data.qpos[:3], data.qpos[3:7] = snap.base_position, snap.base_quaternion
    for name, value in zip(snap.names, snap.positions):
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_kinematics(model, data)
    left, right = ctrl.feet.pose(data, "left"), ctrl.feet.pose(data, "right")
    base = flat(right.rotation)
    rel = base.T @ (left.position - right.position)
    turn = base.T @ flat(left.rotation)
    return [float(rel[0]), float(rel[1]), math.atan2(turn[1, 0], turn[0, 0])]


_FK: dict[int, mujoco.MjData] = {}


_KEYS = ("wbf", "llf", "map_wbf", "map_llf", "mapup_wbf", "mapup_llf", "vmax_wbf", "vmax_llf", "qpv_wbf", "qpv_llf",
         "qp_wbf", "qp_llf")
#: the robot's activity per judged frame (its balancer phase): imitating (double, single), in a
#: support transition (shift, lift, flatten, lower) or walking (the gait generator's legs)
ACTIVITY = {"double": "imitating", "single": "imitating", "shift": "transition", "lift": "transition",
            "flatten": "transition", "lower": "transition", "walk": "walking"}


def _means(fr: list[dict]) -> dict:
    return {"n": len(fr), **{k: float(np.mean([f[k] for f in fr])) for k in _KEYS if k in fr[0]},
            **{k: np.mean([f[k] for f in fr], axis=0).round(3).tolist()
               for k in ("wbf_links", "map_wbf_links", "llf_links", "map_llf_links")}}


def summarise(res: dict) -> dict:
    out = {"falls": int(res["fell_at_s"] is not None), "fell_at_s": res["fell_at_s"],
           "frames_judged": len(res["frames"]), "frames": res["n_frames"], "robot_singles": res["robot_singles"],
           "phys_margin_min_m": min(res["phys_margin"]) if res["phys_margin"] else None,
           "qp_margin_min_m": min(res["qp_margin"]) if res["qp_margin"] else None,
           "qp_p50_ms": float(np.percentile(res["solve_ms"], 50)) if res["solve_ms"] else None,
           "qp_p99_ms": float(np.percentile(res["solve_ms"], 99)) if res["solve_ms"] else None,
           "wall_s": res["wall_s"], "phases": {}, "robot_phases": {}, "attribution": {},
           "end_torso": res.get("end_torso"), "end_feet": res.get("end_feet"), "walk_start": res.get("walk_start")}
    for ph in ("D", "S", "W", "all"):
        fr = [f for f in res["frames"] if ph == "all" or f["phase"] == ph]
        if fr:
            out["phases"][ph] = _means(fr)
    walking = [f for f in res["frames"] if f.get("robot_phase") == "walk"]
    out["robot_walk_frac"] = len(walking) / len(res["frames"]) if res["frames"] else None
    out["robot_walk_not_W_frac"] = (sum(f["phase"] != "W" for f in walking) / len(res["frames"])) if res["frames"] else None
    # after each run of the mapper's walking mode: frames until the robot stops walking
    lags, fr = [], res["frames"]
    for i in range(1, len(fr)):
        if fr[i - 1]["phase"] == "W" and fr[i]["phase"] != "W" and "robot_phase" in fr[i]:
            j = i
            while j < len(fr) and fr[j]["robot_phase"] == "walk" and fr[j]["phase"] != "W":
                j += 1
            lags.append(j - i)
    out["walk_lag_frames"] = lags
    gaits = res.get("gaits", [])
    out["gaits"] = {"n": len(gaits), "planned_steps": [w["planned_steps"] for w in gaits],
                    "steps": [w["steps"] for w in gaits], "stopped": sum(w["stopped"] for w in gaits),
                    "cut_off": sum(w["cut_off"] for w in gaits),
                    "planned_s": [round(w["planned_s"], 1) for w in gaits], "length_s": [round(w["length_s"], 1) for w in gaits]}
    for name, sel in (("standing", lambda f: f.get("robot_phase") not in (None, "walk")), ("walking", lambda f: f.get("robot_phase") == "walk")):
        fr = [f for f in res["frames"] if sel(f)]
        if fr:
            out["robot_phases"][name] = {"n": len(fr), "wbf": float(np.mean([f["wbf"] for f in fr])),
                                         "llf": float(np.mean([f["llf"] for f in fr]))}
    # per (mapper phase, robot activity): where the loss is, mapping vs QP vs physics
    for f in res["frames"]:
        act = ACTIVITY.get(f.get("robot_phase"), "bypass")
        out["attribution"].setdefault(f"{f['phase']}/{act}", []).append(f)
    out["attribution"] = {k: _means(v) for k, v in sorted(out["attribution"].items())}
    out["stance_gap"] = {}
    for ph in ("D", "S", "W"):
        fr = [f for f in res["frames"] if f["phase"] == ph and "stance_robot" in f]
        if fr:
            rob = np.array([f["stance_robot"] for f in fr])
            gaps = {k: np.abs(np.array([f[k] for f in fr]) - rob) for k in ("stance_targets", "stance_step")}
            gaps = {k: np.column_stack([g[:, :2], np.abs(np.arctan2(np.sin(g[:, 2]), np.cos(g[:, 2])))]) for k, g in gaps.items()}
            out["stance_gap"][ph] = {"n": len(fr), **{k: np.median(g, axis=0).tolist() for k, g in gaps.items()},
                                     **{f"{k}_p90": np.percentile(g, 90, axis=0).tolist() for k, g in gaps.items()}}
    return out


def print_attribution(clip: str, s: dict) -> None:
    """Per mapper phase and robot activity: frames, mapping only (aligned / upright), Theta_S, robot."""
    print(f"  {clip} QP run, per mapper phase / robot activity (WBF/LLF): mapping only (lower torso aligned | upright) -> "
          f"QP Theta_S -> robot in physics")
    for key, a in s["attribution"].items():
        cells = [f"{a[w]:.3f}/{a[l]:.3f}" for w, l in (("map_wbf", "map_llf"), ("mapup_wbf", "mapup_llf"), ("qp_wbf", "qp_llf"), ("wbf", "llf")) if w in a]
        print(f"    {key:<14} n={a['n']:4d}  map {cells[0]} | {cells[1]}  ->  qp {cells[2]}  ->  robot {cells[3]}")
    for ph, g in s.get("stance_gap", {}).items():
        t, st = g["stance_targets"], g["stance_step"]
        print(f"    stance {ph} n={g['n']:4d}: |targets' - robot's| (left foot rel. right) median dx {1e3 * t[0]:.0f} dy {1e3 * t[1]:.0f} mm "
              f"dyaw {math.degrees(t[2]):.1f} deg; within a step's limits dx {1e3 * st[0]:.0f} dy {1e3 * st[1]:.0f} mm dyaw {math.degrees(st[2]):.1f} deg")


def _cell(ph: dict, key: str) -> str:
    return f"{ph[key]:.3f}" if ph else "  –  "


def print_table(clip: str, switches: int, false: int, results: dict[str, dict]) -> None:
    print(f"\n{clip}: mapper mode switches {switches} (false {false})")
    print(f"  {'run':<7} {'fall':>4} {'judged':>9} {'robotS':>6} {'D wbf/llf (n)':>20} {'S wbf/llf (n)':>20} "
          f"{'W wbf/llf (n)':>20} {'all wbf/llf':>12} {'robot walking':>13} {'not walking wbf/llf':>19} {'map all':>12} {'CoM min phys/QP [mm]':>21} {'QP p50/p99 [ms]':>16}")
    for label, s in results.items():
        cells = []
        for ph in ("D", "S", "W"):
            p = s["phases"].get(ph)
            cells.append(f"{p['wbf']:.3f}/{p['llf']:.3f} ({p['n']:3d})" if p else "–")
        a = s["phases"].get("all")
        allc = f"{a['wbf']:.3f}/{a['llf']:.3f}" if a else "–"
        mapc = f"{a['map_wbf']:.3f}/{a['map_llf']:.3f}" if a else "–"
        walkc = f"{100 * s['robot_walk_frac']:.0f} %" if s.get("robot_walk_frac") is not None else "–"
        st = s.get("robot_phases", {}).get("standing")
        stc = f"{st['wbf']:.3f}/{st['llf']:.3f}" if st else "–"
        fall = "0" if not s["falls"] else f"1@{s['fell_at_s']:.1f}"
        com = f"{1e3 * s['phys_margin_min_m']:.1f}" if s["phys_margin_min_m"] is not None else "–"
        com += f"/{1e3 * s['qp_margin_min_m']:.1f}" if s["qp_margin_min_m"] is not None else "/–"
        qp = f"{s['qp_p50_ms']:.2f}/{s['qp_p99_ms']:.2f}" if s["qp_p50_ms"] is not None else "–"
        print(f"  {label:<7} {fall:>4} {s['frames_judged']:>4}/{s['frames']:<4} {s['robot_singles']:>6} {cells[0]:>20} "
              f"{cells[1]:>20} {cells[2]:>20} {allc:>12} {walkc:>13} {stc:>19} {mapc:>12} {com:>21} {qp:>16}")
    s = next(iter(results.values()))
    for label, key in (("map", "map"), ("map@v", "vmax"), ("map@qpv", "qpv")):
        cells = []
        for ph in ("D", "S", "W", "all"):
            p = s["phases"].get(ph)
            cells.append(f"{p[key + '_wbf']:.3f}/{p[key + '_llf']:.3f}" + (f" ({p['n']:3d})" if ph != "all" else "") if p else "–")
        print(f"  {label:<7} {'':>4} {'':>9} {'':>6} {cells[0]:>20} {cells[1]:>20} {cells[2]:>20} {cells[3]:>12}")


def _replace(obj, path: list[str], value: float):
    """obj with the (nested) dataclass field at path set to value."""
    head = path[0]
    if len(path) == 1:
        return dataclasses.replace(obj, **{head: value})
    return dataclasses.replace(obj, **{head: _replace(getattr(obj, head), path[1:], value)})


def _settings(solver: str, items: list[str]) -> BalanceSettings:
    """BalanceSettings with FIELD=VALUE overrides; dotted names reach nested settings groups
    (transitions.settle_s, gait.footsteps.max_step_x_m, qp.leg_velocity_scale)."""
    settings = BalanceSettings(qp=QpSettings(solver=solver))
    for item in items:
        key, value = item.split("=", 1)
        try:
            parsed: float | str | None = float(value)
        except ValueError:
            parsed = None if value == "none" else value  # a string setting (walk_stop=off), none: off (ankle_torque_share=none)
        settings = _replace(settings, key.split("."), parsed)
    return BalanceSettings(**{f.name: getattr(settings, f.name) for f in dataclasses.fields(settings)})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clips", nargs="+", default=["walk", "kick", "punch", "dance_a"])
    parser.add_argument("--passes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0, help="noise seed")
    parser.add_argument("--solver", default="osqp", help="QP back end (osqp, daqp, ...)")
    parser.add_argument("--settle-s", type=float, default=1.0)
    parser.add_argument("--tail-s", type=float, default=1.0)
    parser.add_argument("--no-bypass", action="store_true", help="skip the bypass baseline")
    parser.add_argument("--tilt", choices=("on", "off", "both"), default="on",
                        help="send the person's torso tilt to the balancer (off: no torso task; both: run 'qp' "
                             "with it and 'qp-0' without it, on the same mapped stream)")
    parser.add_argument("--upper-frame-blend", type=float, default=1.0,
                        help="motion-mapping's upper_frame_blend: arms and head read this far from the person's lower "
                             "torso (0) to the upper torso (1, GA-LVVJ)")
    parser.add_argument("--heading-window-s", type=float, default=0.0,
                        help="motion-mapping's heading_window_s: a loop start's heading is the mean hip line over this long (0: seed 2)")
    parser.add_argument("--speed", type=float, default=1.0,
                        help="replay speed factor, as mimic replay --speed: the clip's frames come 1/speed as far "
                             "apart (0.5: the person moves at half speed)")
    parser.add_argument("--json", default=None, help="write the summaries here")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="override BalanceSettings fields (floats, strings: walk_stop=off, none: ankle_torque_share=none), e.g. target_gain=0.3, gait.single_s=0.5, gait.footsteps.max_step_x_m=0.08, qp.leg_velocity_scale=0.7")
    args = parser.parse_args()
    if not args.speed > 0:
        parser.error(f"--speed must be > 0, got {args.speed:g}")
    settings = _settings(args.solver, args.set)
    noise = NoiseSettings(jitter_m=0.006, leap_rate=0.005)
    report = {}
    for clip in args.clips:
        seq = read_recording(f"deepmimic:{clip}")
        if args.speed != 1.0:
            seq = dataclasses.replace(seq, times=seq.times / args.speed)
        noisy = apply_noise(seq, noise, seed=args.seed)
        mapping = MapperSettings(upper_frame_blend=args.upper_frame_blend,
                                 mode=ModeSwitchSettings(locomotion=LocomotionSettings(heading_window_s=args.heading_window_s)))
        rows, clean = map_stream(noisy, args.passes, mapping), map_stream(seq, args.passes, mapping)
        switches = sum(r[4] is not None for r in rows)
        false = false_switches(rows, clean)
        runs = {}
        if args.tilt == "both":
            runs["qp-0"] = summarise(run_clip(rows, False, settings, args.settle_s, args.tail_s, tilt=False))
        runs["qp"] = summarise(run_clip(rows, False, settings, args.settle_s, args.tail_s, tilt=args.tilt != "off"))
        if not args.no_bypass:
            runs["bypass"] = summarise(run_clip(rows, True, settings, args.settle_s, args.tail_s))
        print_table(clip, switches, false, runs)
        cmds = [r[5] for r in rows if r[5] is not None]
        print(f"  walk commands {len(cmds)}: |dx, dy| " + ", ".join(f"{math.hypot(c.dx_m, c.dy_m):.2f}" for c in cmds)
              + " m, |ω| " + ", ".join(f"{abs(c.dtheta_rad):.2f}" for c in cmds) + " rad")
        if cmds:
            total = reduce(compose, cmds)
            t, f = runs["qp"]["end_torso"], runs["qp"]["end_feet"]
            print(f"  the commands compose to dx {total.dx_m:.3f} dy {total.dy_m:.3f} m, dθ {total.dtheta_rad:.3f} rad; "
                  f"the qp robot's torso ended at x {t[0]:.3f} y {t[1]:.3f} m, yaw {t[2]:.3f} rad (feet midpoint "
                  f"{f[0]:.3f}, {f[1]:.3f}, heading {f[2]:.3f}) after --tail-s {args.tail_s:g} s (a long walk needs a long tail)")
            if runs["qp"].get("walk_start") is not None:
                start = WalkCommand(*runs["qp"]["walk_start"])
                goal = compose(start, total)
                print(f"  from the feet's stance when the first walk began (x {start.dx_m:.3f} y {start.dy_m:.3f} m, heading "
                      f"{start.dtheta_rad:.4f} rad) the commands end at x {goal.dx_m:.3f} y {goal.dy_m:.3f} m, heading "
                      f"{goal.dtheta_rad:.3f} rad: the feet are {1e3 * math.hypot(f[0] - goal.dx_m, f[1] - goal.dy_m):.1f} mm "
                      f"and {abs(math.remainder(f[2] - goal.dtheta_rad, math.tau)):.3f} rad from there")
        for label, s_ in runs.items():
            g = s_.get("gaits", {})
            if g.get("n"):
                lag = s_["walk_lag_frames"]
                print(f"  {label} gaits {g['n']} (stopped early {g['stopped']}, cut off by the run's end {g['cut_off']}): steps planned {g['planned_steps']} "
                      f"walked {g['steps']}, planned {g['planned_s']} s, length {g['length_s']} s; robot walking while "
                      f"the mapper is not: {100 * s_['robot_walk_not_W_frac']:.0f} % of frames; frames walking after the "
                      f"mapper left walking: {lag}")
        print_attribution(clip, runs["qp"])
        report[clip] = {"switches": switches, "false_switches": false, **runs}
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
