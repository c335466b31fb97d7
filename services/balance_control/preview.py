"""ZMP preview control on the cart-table / linear inverted pendulum model (Kajita et al. 2003, with integral action).

The gains come from scipy's discrete Riccati solver. The closed loop is then simulated without a
Python loop over the periods: the preview feed-forward of every period is one correlation of the
reference with the gains (numpy, C), and the loop itself, a 4-state linear system (the ZMP error integral and
the CoM position, velocity, acceleration) driven by the reference and that feed-forward, is run in
its modal coordinates: one first-order complex recursion per mode, each a C-level
``scipy.signal.lfilter``. Hand-written because no library simulates a discrete state-space system
from an initial state without a Python loop (``scipy.signal.dlsim`` loops per sample in Python). A
37 s walk (3 700 periods) took ~50-60 ms to plan with the per-period loop, long enough to stall the
100 Hz balance loop for several periods at a walk's start and stop; the two agree within 1e-9 m
(tests/balance/test_balance_gait.py). Should the closed loop ever be defective (a repeated pole, an
ill-conditioned mode basis), the per-period loop is used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg import solve_discrete_are
from scipy.signal import lfilter

from shared.errors import ModelError

GRAVITY = 9.81


@dataclass(frozen=True)
class PreviewSettings:
    """Attributes: dt_s period [s]; com_height_m LIPM height [m]; horizon_s preview length [s];
    q_error weight on the ZMP error; r_jerk weight on the CoM jerk."""

    dt_s: float = 0.01
    com_height_m: float = 0.26
    horizon_s: float = 1.6
    q_error: float = 1.0
    r_jerk: float = 1e-6

    def __post_init__(self) -> None:
        if self.dt_s <= 0 or self.com_height_m <= 0 or self.horizon_s < self.dt_s:
            raise ModelError("PreviewSettings: need dt_s > 0, com_height_m > 0, horizon_s >= dt_s")


class PreviewGains(NamedTuple):
    """u_k = -gi * sum(e) - gx @ x_k - sum_{j>=0} gd[j] * zmp_ref[k + 1 + j]  (Kajita's G_p(j + 1))."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    gi: float
    gx: np.ndarray
    gd: np.ndarray


@lru_cache(maxsize=64)
def preview_gains(settings: PreviewSettings) -> PreviewGains:
    """Optimal preview gains from the discrete Riccati equation of the augmented (error, state) system."""
    dt, zc = settings.dt_s, settings.com_height_m
    A = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    B = np.array([[dt ** 3 / 6], [dt * dt / 2], [dt]])
    C = np.array([[1.0, 0.0, -zc / GRAVITY]])
    At = np.block([[np.eye(1), C @ A], [np.zeros((3, 1)), A]])
    Bt = np.vstack([C @ B, B])
    It = np.array([[1.0], [0.0], [0.0], [0.0]])
    Q = np.diag([settings.q_error, 0.0, 0.0, 0.0])
    R = np.array([[settings.r_jerk]])
    P = solve_discrete_are(At, Bt, Q, R)
    inv = np.linalg.inv(R + Bt.T @ P @ Bt)
    K = inv @ Bt.T @ P @ At
    Ac = At - Bt @ K
    n = int(round(settings.horizon_s / dt))
    gd = np.empty(n)
    gd[0] = -K[0, 0]
    X = -Ac.T @ P @ It
    for j in range(1, n):
        gd[j] = (inv @ Bt.T @ X).item()
        X = Ac.T @ X
    return PreviewGains(A, B, C, float(K[0, 0]), K[0, 1:].copy(), gd)


class ComTrajectory(NamedTuple):
    """Sampled CoM (k, 2) position [m], velocity [m/s] and the model's ZMP (k, 2) [m]."""

    position: np.ndarray
    velocity: np.ndarray
    zmp: np.ndarray


class ClosedLoop(NamedTuple):
    """The preview-controlled cart-table as s_{i+1} = M s_i + N [ref_i, ff_i], s = (error integral before
    period i, CoM position, velocity, acceleration), per axis; its modes M = V diag(poles) V⁻¹ (None
    when M is defective or its mode basis ill-conditioned)."""

    M: np.ndarray
    N: np.ndarray
    poles: np.ndarray | None
    V: np.ndarray | None
    Vinv: np.ndarray | None


@lru_cache(maxsize=64)
def closed_loop(settings: PreviewSettings) -> ClosedLoop:
    """u_i = -gi·e_i - gx·x_i - ff_i with e_i = e_{i-1} + C x_i - ref_i and x_{i+1} = A x_i + B u_i, as one
    linear system in (e_{i-1}, x_i)."""
    g = preview_gains(settings)
    b, c = g.B[:, 0], g.C[0]
    M = np.zeros((4, 4))
    M[0, 0], M[0, 1:] = 1.0, c
    M[1:, 0] = -b * g.gi
    M[1:, 1:] = g.A - np.outer(b, g.gi * c + g.gx)
    N = np.zeros((4, 2))
    N[0, 0] = -1.0
    N[1:, 0], N[1:, 1] = b * g.gi, -b
    poles, V = np.linalg.eig(M)
    if np.linalg.cond(V) > 1e6:  # defective (repeated pole) or nearly so: its modes would amplify rounding
        return ClosedLoop(M, N, None, None, None)
    return ClosedLoop(M, N, poles, V, np.linalg.inv(V))


def preview_com(
    zmp_ref: np.ndarray, com0: np.ndarray, settings: PreviewSettings,
    velocity0: np.ndarray | None = None, acceleration0: np.ndarray | None = None, error0: np.ndarray | None = None,
) -> ComTrajectory:
    """CoM trajectory whose cart-table ZMP follows zmp_ref (k, 2), starting at com0 (2,), at rest
    unless velocity0 / acceleration0 (2,) are given; error0 (2,) is the integral of the ZMP error
    so far. With a trajectory's own state at period i (position, velocity, acceleration from its
    ZMP, the summed error before i), preview_com(ref[i:], ...) continues it exactly: a gait that
    changes its future footsteps re-plans the CoM from where it is (Gait.stop).

    The reference is held at its last value beyond its end for the preview window.
    """
    ref = np.asarray(zmp_ref, dtype=float)
    if ref.ndim != 2 or ref.shape[1] != 2 or len(ref) == 0 or not np.all(np.isfinite(ref)):
        raise ModelError(f"zmp_ref must be a finite (k, 2) array with k >= 1, got shape {ref.shape}")
    g = preview_gains(settings)
    n, k = len(g.gd), len(ref)
    padded = np.vstack([ref, np.repeat(ref[-1:], n + 1, axis=0)])
    s0 = np.zeros((4, 2))  # error integral, CoM position, velocity, acceleration per axis
    s0[1] = com0
    if velocity0 is not None:
        s0[2] = velocity0
    if acceleration0 is not None:
        s0[3] = acceleration0
    if error0 is not None:
        s0[0] = error0
    ff = np.empty((k, 2))  # Σ_j gd[j]·ref[i + 1 + j]: a correlation of the padded reference with the gains
    for axis in range(2):
        ff[:, axis] = np.correlate(padded[1:k + n, axis], g.gd, mode="valid")
    loop = closed_loop(settings)
    if loop.poles is None:
        states = _simulate_loop(loop, s0, ref, ff)
    else:
        states = _simulate_modes(loop, s0, ref, ff)
    c2 = g.C[0, 2]
    return ComTrajectory(states[:, 1].copy(), states[:, 2].copy(), states[:, 1] + c2 * states[:, 3])


@lru_cache(maxsize=64)
def start_response(settings: PreviewSettings, n_start: int) -> ComTrajectory:
    """A walk plan's response, per axis, to a unit offset of the CoM it starts from (``Gait.rebase``).

    The offset enters the initial position (1) and the start shift's ZMP reference, which ramps from
    the CoM to the first stance foot over n_start periods (1 - (i + 1) / n_start, 0 after). Run until
    the closed loop's slowest mode has decayed below 1e-16; read-only arrays (cached)."""
    loop = closed_loop(settings)
    slowest = float(np.max(np.abs(loop.poles if loop.poles is not None else np.linalg.eigvals(loop.M))))
    if not slowest < 1.0:
        raise ModelError(f"the preview-controlled loop is not stable (pole magnitude {slowest:.6f})")
    tail = int(math.ceil(math.log(1e-16) / math.log(slowest)))
    ref = np.zeros((n_start + tail, 2))
    ref[:n_start] = (1.0 - np.arange(1, n_start + 1) / n_start)[:, None]
    traj = preview_com(ref, np.ones(2), settings)
    out = ComTrajectory(traj.position[:, 0].copy(), traj.velocity[:, 0].copy(), traj.zmp[:, 0].copy())
    for a in out:
        a.setflags(write=False)
    return out


def _simulate_modes(loop: ClosedLoop, s0: np.ndarray, ref: np.ndarray, ff: np.ndarray) -> np.ndarray:
    """States (k, 4, 2) at periods 0..k-1: per mode m, z_{i+1} = p_m z_i + q_i with q = V⁻¹ N w, z_0 = V⁻¹ s0.

    M is real, so its complex modes come in conjugate pairs whose coordinates stay conjugate (real
    s0 and inputs): one mode of each pair is run and counted twice in s = Σ V_m z_m (real part),
    and every product is a plain 2-D one per axis (a stacked ``matmul`` of (4, 2) by (2, k) took
    0.4 ms for a 37 s walk)."""
    k = len(ref)
    keep = loop.poles.imag >= 0  # the real poles and one of each conjugate pair
    poles, vn, z0 = loop.poles[keep], (loop.Vinv @ loop.N)[keep], (loop.Vinv @ s0)[keep]  # z0: (modes, 2 axes)
    v = loop.V[:, keep] * np.where(poles.imag > 0, 2.0, 1.0)
    states = np.empty((k, 4, 2))
    for axis in range(2):
        z = np.empty((len(poles), k), dtype=complex)
        z[:, 0] = z0[:, axis]
        if k > 1:
            q = vn @ np.stack([ref[:-1, axis], ff[:-1, axis]])  # (modes, k - 1)
            for m, pole in enumerate(poles):
                # z_i = pole·z_{i-1} + q_{i-1}: lfilter's y_i = pole·y_{i-1} + x_i on x = q_0..q_{k-2}, from zi = pole·z_0
                z[m, 1:], _ = lfilter([1.0], [1.0, -pole], q[m], zi=[pole * z0[m, axis]])
        states[:, :, axis] = (v.real @ z.real - v.imag @ z.imag).T
    return states


def _simulate_loop(loop: ClosedLoop, s0: np.ndarray, ref: np.ndarray, ff: np.ndarray) -> np.ndarray:
    """The same states by the per-period recursion (the fallback, and the reference in the tests)."""
    states = np.empty((len(ref), 4, 2))
    s = s0.copy()
    for i in range(len(ref)):
        states[i] = s
        s = loop.M @ s + loop.N @ np.stack([ref[i], ff[i]])
    return states
