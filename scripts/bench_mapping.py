"""Benchmark GA-LVVJ (streaming p50/p99, batch frames/s) against a mink differential-IK baseline.

Both map the same Kinect frames of DeepMimic clips (services.capture_replay.readers.deepmimic;
NAO-FK synthesised skeletons when the reader is missing) to the NAO and are scored with seed 2's
WBF / LLF similarity (the robot posed by NAO forward kinematics at the mapped angles).

The IK baseline: mink on the project's NAO model (base fixed; the 15 joints GA-LVVJ + head
pitch map are free, the rest frozen with DofFreezingTask), one AxisAlignTask per link (upper
arms, forearms, thighs, tibias, head) pointing the NAO link along the person's link direction,
taken either in the person's ground frame ("IKg", WBF's view) or in its upper/lower torso frames
("IKt", LLF's view, as GA-LVVJ), a tiny posture task, ConfigurationLimit, daqp; warm-started from the
previous frame and iterated until every link is within 1e-4 (axis error) or 20 steps.

Run: .venv/bin/python scripts/bench_mapping.py [--clips walk kick punch dance_a] [--ik-frames 120]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from shared.robots import nao
from services.evaluation.nao_links import NaoSkeleton, nao_joint_limits, to_camera
from services.evaluation.similarity import base_frames, similarity
from services.motion_mapping.ga_lvvj import JOINTS, ga_lvvj, ga_lvvj_frame, limits_array
from services.motion_mapping.head_hands import head_angles
from services.motion_mapping.mapper import MapperSettings, MotionMapper
from shared.skeleton import JOINT_INDEX as J
from shared.skeleton import SkeletonSequence

MAPPED = JOINTS + ("HeadPitch",)
#: link (parent point, child point) -> the joint whose body carries the link
_LINKS = {
    ("ShoulderLeft", "ElbowLeft"): "LShoulderRoll", ("ElbowLeft", "WristLeft"): "LElbowRoll",
    ("ShoulderRight", "ElbowRight"): "RShoulderRoll", ("ElbowRight", "WristRight"): "RElbowRoll",
    ("HipLeft", "KneeLeft"): "LHipPitch", ("KneeLeft", "AnkleLeft"): "LKneePitch",
    ("HipRight", "KneeRight"): "RHipPitch", ("KneeRight", "AnkleRight"): "RKneePitch",
    ("Neck", "Head"): "HeadPitch",
}


def load_clip(name: str) -> SkeletonSequence:
    try:
        from services.capture_replay.readers.deepmimic import read_deepmimic
    except ImportError:
        return synthetic_clip(name)
    return read_deepmimic(name)


def synthetic_clip(name: str, n: int = 300) -> SkeletonSequence:
    """NAO-FK skeletons on smooth joint trajectories, scaled to human size, with 5 mm noise."""
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    sk, lim = NaoSkeleton.default(), nao_joint_limits()
    t = np.arange(n) / 30.0
    frames = []
    phase = rng.uniform(0, 2 * np.pi, len(MAPPED))
    for k in range(n):
        q = {}
        for i, j in enumerate(MAPPED):
            lo, hi = lim[j]
            q[j] = 0.5 * (lo + hi) + 0.35 * (hi - lo) * np.sin(2 * np.pi * 0.5 * t[k] + phase[i])
        frames.append(to_camera(sk.pose(q)) * 3.0 + rng.normal(0, 0.005, (25, 3)))
    return SkeletonSequence.from_positions(np.stack(frames), 30.0, source=f"synthetic:{name}")


def robot_points(sk: NaoSkeleton, angles: np.ndarray) -> np.ndarray:
    """(T, 25, 3) NAO skeletons (camera convention) for (T, len(MAPPED)) angles."""
    return np.stack([to_camera(sk.pose(dict(zip(MAPPED, a.tolist())))) for a in angles])


class MinkIK:
    """The numerical baseline: mink differential IK aligning the NAO's links with the person's."""

    def __init__(self, frame: str = "ground", iters: int = 20, tol_rad: float = 1e-4) -> None:
        import mink

        self.mink, self.iters, self.tol, self.frame = mink, iters, tol_rad, frame
        self.steps: list[int] = []
        spec = mujoco.MjSpec.from_file(str(nao.MODEL_DIR / "nao.xml"))
        for j in spec.joints:
            if j.type == mujoco.mjtJoint.mjJNT_FREE:
                spec.delete(j)  # base fixed: the torso is the reference both mappers share
                break
        self.model = spec.compile()
        data = mujoco.MjData(self.model)
        mujoco.mj_kinematics(self.model, data)
        rest = NaoSkeleton(self.model).pose({})
        self.tasks = {}
        for (a, b), holder in _LINKS.items():
            body = int(self.model.jnt_bodyid[self.model.joint(holder).id])
            axis = data.xmat[body].reshape(3, 3).T @ (rest[J[b]] - rest[J[a]])
            self.tasks[(a, b)] = mink.AxisAlignTask(body, "body", axis=axis / np.linalg.norm(axis), cost=1.0, lm_damping=1e-6)
        self.config = mink.Configuration(self.model)
        q0 = self.model.qpos0.copy()
        for n in MAPPED:
            lo, hi = self.model.joint(n).range
            q0[self.model.joint(n).qposadr[0]] = np.clip(np.pi / 2 if "ShoulderPitch" in n else 0.0, lo, hi)
        self.config.update(q0)
        self.posture = mink.PostureTask(self.model, cost=1e-4)
        self.posture.set_target(q0)
        free = {int(self.model.joint(n).dofadr[0]) for n in MAPPED}
        self.constraints = [mink.DofFreezingTask(self.model, [i for i in range(self.model.nv) if i not in free])]
        self.limits = [mink.ConfigurationLimit(self.model)]
        self.qadr = [int(self.model.joint(n).qposadr[0]) for n in MAPPED]

    def solve(self, human: np.ndarray) -> np.ndarray:
        """Angles (MAPPED order) for one (25, 3) camera-frame skeleton, warm-started from the last."""
        if self.frame == "ground":  # rows: the person's ground frame X fwd, Y left, Z up = the robot's world axes
            upper = lower = base_frames(human)
        else:  # the person's upper / lower torso frames = the NAO torso's axes
            upper, lower = _torso_frame(human, "SpineMid", "SpineShoulder", "Shoulder"), _torso_frame(human, "SpineBase", "SpineMid", "Hip")
        for (a, b), task in self.tasks.items():
            d = (lower if a.startswith(("Hip", "Knee")) else upper) @ (human[J[b]] - human[J[a]])
            task.set_target(d / max(np.linalg.norm(d), 1e-12))
        tasks = [*self.tasks.values(), self.posture]
        for k in range(self.iters):
            v = self.mink.solve_ik(self.config, tasks, 1.0, "daqp", damping=1e-6, limits=self.limits, constraints=self.constraints)
            self.config.integrate_inplace(v, 1.0)
            if max(np.linalg.norm(t.compute_error(self.config)) for t in self.tasks.values()) < self.tol:
                break
            if np.linalg.norm(v) < 1e-7:
                break
        self.steps.append(k + 1)
        return self.config.q[self.qadr].copy()


def _torso_frame(p: np.ndarray, low: str, high: str, pair: str) -> np.ndarray:
    """Rows X fwd, Y left, Z up of a torso segment (Z = low -> high, Y from the right to the left ``pair`` point)."""
    z = p[J[high]] - p[J[low]]
    z = z / np.linalg.norm(z)
    x = np.cross(p[J[pair + "Left"]] - p[J[pair + "Right"]], z)
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def ga_angles(positions: np.ndarray, lohi, head_lim) -> np.ndarray:
    a = ga_lvvj(positions, lohi)
    hp = np.clip(head_angles(positions)[1], *head_lim)
    return np.concatenate([a, hp[:, None]], axis=1)


def _ik_run(ik: MinkIK, P: np.ndarray, sk: NaoSkeleton):
    ik.steps.clear()
    angles, times = [], []
    for p in P:
        t0 = time.perf_counter_ns()
        angles.append(ik.solve(p))
        times.append(time.perf_counter_ns() - t0)
    s = similarity(P, robot_points(sk, np.array(angles)))
    return np.median(np.array(times) / 1e3), float(s.wbf.mean()), float(s.llf.mean()), float(np.mean(ik.steps))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clips", nargs="+", default=["walk", "kick", "punch", "dance_a"])
    ap.add_argument("--ik-frames", type=int, default=120, help="frames per clip given to the IK baseline")
    ap.add_argument("--batch-frames", type=int, default=200_000)
    ap.add_argument("--stream-reps", type=int, default=40, help="passes over each clip for the streaming percentiles")
    args = ap.parse_args()
    lim = nao_joint_limits()
    lohi = limits_array(lim)
    sk = NaoSkeleton.default()
    rows, sources = [], set()
    for name in args.clips:
        seq = load_clip(name)
        sources.add("synthetic NAO-FK" if seq.source.startswith("synthetic") else "DeepMimic reader")
        P = seq.positions
        for p in P[:50]:
            ga_lvvj_frame(p, lohi)  # warm-up
        ts = []
        for _ in range(args.stream_reps):
            for p in P:
                t0 = time.perf_counter_ns()
                ga_lvvj_frame(p, lohi)
                ts.append(time.perf_counter_ns() - t0)
        ts = np.array(ts) / 1e3
        big = np.tile(P, (int(np.ceil(args.batch_frames / len(P))), 1, 1))[: args.batch_frames]
        ga_lvvj(big[:1000], lohi)
        t0 = time.perf_counter()
        ga_lvvj(big, lohi)
        fps = len(big) / (time.perf_counter() - t0)
        mapper = MotionMapper(lim)
        t0 = time.perf_counter()
        mapper.map_sequence(seq)
        mapper_us = (time.perf_counter() - t0) / len(P) * 1e6
        # MotionMapper.step (the service's streaming path) at the seed's frame and with the arms read
        # half way to the pelvis (upper_frame_blend 0.5), interleaved clip pass by clip pass
        steppers = {b: MotionMapper(lim, MapperSettings(upper_frame_blend=b)) for b in (1.0, 0.5)}
        step_us = {b: [] for b in steppers}
        for _ in range(args.stream_reps):
            for b, m in steppers.items():
                m.reset()
                for k in range(len(P)):
                    t0 = time.perf_counter_ns()
                    m.step(P[k], float(seq.times[k]), tracking=seq.tracking[k])
                    step_us[b].append((time.perf_counter_ns() - t0) / 1e3)
        ga = ga_angles(P, lohi, lim["HeadPitch"])
        s_ga = similarity(P, robot_points(sk, ga))
        n = min(args.ik_frames, len(P))
        s_sub = similarity(P[:n], robot_points(sk, ga[:n]))
        ik_g = _ik_run(MinkIK("ground"), P[:n], sk)
        ik_t = _ik_run(MinkIK("torso"), P[:n], sk)
        rows.append(dict(clip=name, frames=len(P), p50=np.median(ts), p99=np.percentile(ts, 99), fps=fps, mapper=mapper_us,
                         wbf=float(s_ga.wbf.mean()), llf=float(s_ga.llf.mean()), n=n, sub=(float(s_sub.wbf.mean()), float(s_sub.llf.mean())),
                         ik_g=ik_g, ik_t=ik_t, step={b: (np.median(v), np.percentile(v, 99)) for b, v in step_us.items()}))
    print(f"source: {', '.join(sorted(sources))}; GA-LVVJ streaming = ga_lvvj_frame per frame ({args.stream_reps} passes), batch = ga_lvvj on {args.batch_frames} frames")
    print("\nGA-LVVJ (whole clip)")
    print(f"{'clip':<9}{'frames':>7}{'p50 us':>8}{'p99 us':>8}{'batch f/s':>11}{'mapper us/f':>12}{'WBF':>7}{'LLF':>7}")
    for r in rows:
        print(f"{r['clip']:<9}{r['frames']:>7d}{r['p50']:>8.1f}{r['p99']:>8.1f}{r['fps']:>11.0f}{r['mapper']:>12.1f}{r['wbf']:>7.4f}{r['llf']:>7.4f}")
    print("\nsame frames: GA-LVVJ vs mink IK (links aligned in the person's ground frame | in its torso frames)")
    print(f"{'clip':<9}{'n':>5}{'GA us':>7}{'GA WBF':>8}{'GA LLF':>8} |{'IKg us':>8}{'steps':>6}{'WBF':>7}{'LLF':>7}{'ratio':>7}"
          f" |{'IKt us':>8}{'steps':>6}{'WBF':>7}{'LLF':>7}{'ratio':>7}")
    for r in rows:
        g, t = r["ik_g"], r["ik_t"]
        print(f"{r['clip']:<9}{r['n']:>5d}{r['p50']:>7.1f}{r['sub'][0]:>8.4f}{r['sub'][1]:>8.4f} |{g[0]:>8.0f}{g[3]:>6.1f}{g[1]:>7.4f}{g[2]:>7.4f}"
              f"{g[0] / r['p50']:>6.0f}x |{t[0]:>8.0f}{t[3]:>6.1f}{t[1]:>7.4f}{t[2]:>7.4f}{t[0] / r['p50']:>6.0f}x")
    print("us = median time per frame; ratio = IK median / GA-LVVJ streaming median; steps = mean IK iterations per frame.")
    print("\nMotionMapper.step per frame (angles, holds, mode, locomotion; interleaved): upper_frame_blend 1 (seed) vs 0.5")
    print(f"{'clip':<9}{'1: p50 us':>11}{'p99 us':>8}{'0.5: p50 us':>13}{'p99 us':>8}{'ratio p50':>11}")
    for r in rows:
        (a50, a99), (b50, b99) = r["step"][1.0], r["step"][0.5]
        print(f"{r['clip']:<9}{a50:>11.1f}{a99:>8.1f}{b50:>13.1f}{b99:>8.1f}{b50 / a50:>10.2f}x")


if __name__ == "__main__":
    main()
