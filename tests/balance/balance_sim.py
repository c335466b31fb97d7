"""Closed-loop harness for the balance tests: BalanceController -> Simulator (MuJoCo physics), 10 ms periods."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import NamedTuple

import numpy as np

from services.balance_control.controller import BalanceController, BalanceSettings, ControlOutput, MeasuredState
from services.balance_control.footsteps import WalkCommand
from services.simulation.physics import Simulator
from services.simulation.snapshot import RobotSnapshot
from shared.robots.nao import stand_pose

PERIOD_S = 0.01
SIDES = ("left", "right")


class Period(NamedTuple):
    """One control period after the physics step: time [s], snapshot, command sent (None when
    bypassed), physical sole-site positions [m] and foot tilt from the vertical [rad] by side."""

    t: float
    snap: RobotSnapshot
    out: ControlOutput | None
    feet: dict[str, np.ndarray]
    tilt: dict[str, float]
    yaw: dict[str, float]


def stand_with(**offsets: float) -> dict[str, float]:
    """The stand pose with joint offsets [rad] added."""
    st = stand_pose()
    return {**st, **{k: st[k] + v for k, v in offsets.items()}}


def run(
    seconds: float,
    targets: Callable[[float], Mapping[str, float] | None] = lambda t: None,
    mode: Callable[[float], str] = lambda t: "double",
    walk: WalkCommand | None = None,
    bypass: bool = False,
    settings: BalanceSettings | None = None,
    until: Callable[[Period], bool] | None = None,
    walks_at: Mapping[float, WalkCommand] | None = None,
) -> tuple[list[Period], Simulator, BalanceController]:
    """Run the loop for `seconds` of simulated time (stops early at a fall or when until() holds).

    bypass sends the targets to the simulator directly (the baseline without balance control).
    walk is sent in the first period; walks_at: more walks, each sent in the first period at or
    after its time [s] (a walk sent while one is under way waits as a walk of its own).
    """
    later = sorted((walks_at or {}).items())
    sim = Simulator("nao")
    ctrl = BalanceController(settings or BalanceSettings())
    sites = {s: sim.model.site(f"{s[0]}_foot").id for s in SIDES}
    periods: list[Period] = []
    for k in range(int(round(seconds / PERIOD_S))):
        t = k * PERIOD_S
        snap = sim.snapshot()
        goal = targets(t)
        if bypass:
            names = [j for j in (goal or {}) if j != "RHipYawPitch"]
            sim.command(names, [goal[j] for j in names])
            out = None
        else:
            measured = MeasuredState(dict(zip(snap.names, snap.positions)), snap.base_position, snap.base_quaternion)
            sent = walk if k == 0 else None
            if later and t + 1e-9 >= later[0][0]:
                sent = later.pop(0)[1]
            out = ctrl.step(goal, mode(t), sent, measured)
            sim.command(out.names, out.positions, out.velocities)
        sim.step(PERIOD_S)
        d = sim.data
        feet = {s: d.site_xpos[i].copy() for s, i in sites.items()}
        tilt = {s: math.acos(min(1.0, float(d.site_xmat[i][8]))) for s, i in sites.items()}
        yaw = {s: math.atan2(float(d.site_xmat[i][3]), float(d.site_xmat[i][0])) for s, i in sites.items()}
        period = Period(t + PERIOD_S, sim.snapshot(), out, feet, tilt, yaw)
        periods.append(period)
        if period.snap.fallen or (until is not None and until(period)):
            break
    return periods, sim, ctrl


def feet_frame(period: Period) -> tuple[np.ndarray, float]:
    """Midpoint of the sole sites (x, y) [m] and mean heading [rad] of the feet, from the physics."""
    left, right = period.yaw["left"], period.yaw["right"]
    heading = left + 0.5 * math.atan2(math.sin(right - left), math.cos(right - left))
    return (period.feet["left"][:2] + period.feet["right"][:2]) / 2, heading


def start_walk(ctrl: BalanceController, command: WalkCommand, mode: str = "double",
               targets: Mapping[str, float] | None = None, within: int = 8):
    """Step ``ctrl`` (kinematically, no physics) until ``command`` has started walking and return its
    gait: a queued walk is planned one stage per period first (BalanceSettings.walk_plan_in_stages)."""
    ctrl.step(targets, mode, command)
    for _ in range(within):
        if ctrl.gait is not None:
            return ctrl.gait
        ctrl.step(targets, mode)
    raise AssertionError(f"the walk {command} did not start within {within} periods")
