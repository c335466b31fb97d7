"""ZMP preview control on the cart-table / linear inverted pendulum model (Kajita et al. 2003, with integral action)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np
from scipy.linalg import solve_discrete_are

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


@lru_cache(maxsize=8)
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
    if ref.ndim != 2 or ref.shape[1] != 2 or not np.all(np.isfinite(ref)):
        raise ModelError(f"zmp_ref must be a finite (k, 2) array, got shape {ref.shape}")
    g = preview_gains(settings)
    n, k = len(g.gd), len(ref)
    padded = np.vstack([ref, np.repeat(ref[-1:], n + 1, axis=0)])
    x = np.zeros((3, 2))
    x[0] = com0
    if velocity0 is not None:
        x[1] = velocity0
    if acceleration0 is not None:
        x[2] = acceleration0
    err = np.zeros(2) if error0 is None else np.array(error0, dtype=float)
    pos, vel, zmp = np.empty((k, 2)), np.empty((k, 2)), np.empty((k, 2))
    for i in range(k):
        p = (g.C @ x)[0]
        pos[i], vel[i], zmp[i] = x[0], x[1], p
        err += p - padded[i]
        u = -g.gi * err - g.gx @ x - g.gd @ padded[i + 1:i + 1 + n]
        x = g.A @ x + g.B @ u[None, :]
    return ComTrajectory(pos, vel, zmp)
