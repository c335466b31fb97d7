"""The planner's compiled kernels against independent numpy/scipy computations, and the warm-up."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from planning_cases import CONTINUOUS, SPEC_LIMITS, random_case
from scipy.linalg import solve_banded

from services.trajectory_planning import kernels
from services.trajectory_planning.planner import PlannerSettings, TrajectoryPlanner
from services.trajectory_planning.validate import ValidationSettings, unwrap_continuous

ROOT = Path(__file__).resolve().parents[2]
KERNELS = ("spline_sections", "integrate_phases", "sample", "check_path", "_knot_velocities")


@pytest.mark.parametrize("n", [2, 3, 7, 20])
def test_knot_velocities_solve_the_clamped_spline_system(n):
    rng = np.random.default_rng(n)
    h = rng.uniform(0.05, 2.0, n)
    delta = rng.normal(0.0, 0.5, (6, n))
    v = np.zeros((6, n + 1))
    v[:, 0] = rng.normal(0.0, 0.3, 6)
    assert kernels._knot_velocities(h, delta, v, np.empty(n), np.empty(n))
    # the same rows as a banded matrix: h_i·v[i-1] + 2(h_{i-1} + h_i)·v[i] + h_{i-1}·v[i+1] = 3(h_i·δ_{i-1} + h_{i-1}·δ_i)
    m = n - 1
    banded = np.zeros((3, m))
    banded[0, 1:] = h[: m - 1]  # super-diagonal: h_{i-1} of row i
    banded[1] = 2.0 * (h[:-1] + h[1:])
    banded[2, :-1] = h[2:]  # sub-diagonal: h_i of row i
    rhs = 3.0 * (h[1:] * delta[:, :-1] + h[:-1] * delta[:, 1:])
    rhs[:, 0] -= h[1] * v[:, 0]
    expected = solve_banded((1, 1), banded, rhs.T).T
    np.testing.assert_allclose(v[:, 1:-1], expected, rtol=1e-12, atol=1e-12)
    assert np.all(v[:, -1] == 0.0)


def test_sampling_evaluates_each_sample_on_the_phase_it_falls_in():
    rng = np.random.default_rng(3)
    dt, width = 0.01, 12
    table = np.empty((5, 6, width))
    durations = rng.uniform(0.0, 0.3, (6, width))
    durations[:, 3] = 0.0  # a zero-length phase covers no sample
    table[0] = np.cumsum(durations, axis=1) - durations
    table[0, :, 0] = 0.0
    table[1:] = rng.normal(0.0, 1.0, (4, 6, width))
    n_samples = int(table[0].max() / dt) + 5
    end = rng.normal(0.0, 1.0, 6)
    out, lowest, highest = np.empty((3, n_samples, 6)), np.empty(6), np.empty(6)
    kernels.sample(table, n_samples, dt, end, out, lowest, highest)
    times = np.arange(n_samples) * dt
    for k in range(6):
        first = np.ceil(table[0, k] / dt - 1e-9)
        first[0] = 0
        phase = np.searchsorted(first, np.arange(n_samples), side="right") - 1  # the last phase starting at or before
        tau = times - table[0, k, phase]
        p, v, a, j = (table[r, k, phase] for r in range(1, 5))
        np.testing.assert_allclose(out[0, :-1, k], (p + v * tau + a * tau**2 / 2 + j * tau**3 / 6)[:-1], atol=1e-12)
        np.testing.assert_allclose(out[1, :-1, k], (v + a * tau + j * tau**2 / 2)[:-1], atol=1e-12)
        np.testing.assert_allclose(out[2, :-1, k], (a + j * tau)[:-1], atol=1e-12)
        assert out[0, -1, k] == end[k] and out[1, -1, k] == 0.0 and out[2, -1, k] == 0.0
        assert lowest[k] == out[0, :, k].min() and highest[k] == out[0, :, k].max()


def _check(w, q0, max_step=0.6, max_start_step=np.pi, winding=np.inf):
    lower = np.where(CONTINUOUS, -np.finfo(float).max, SPEC_LIMITS.position_lower)
    upper = np.where(CONTINUOUS, np.finfo(float).max, SPEC_LIMITS.position_upper)
    points, step = np.empty((6, len(w) + 1)), np.empty(len(w))
    ok = kernels.check_path(np.ascontiguousarray(w), q0, lower, upper, CONTINUOUS, winding, max_start_step, max_step, points, step)
    return ok, points.T, step


def test_path_check_unwraps_like_numpy_and_refuses_what_the_full_checks_must_name():
    waypoints, q0, _ = random_case(5)
    ok, points, step = _check(waypoints, q0)
    assert ok
    assert np.array_equal(points[0], q0)
    assert np.array_equal(points[1:], unwrap_continuous(waypoints, q0, CONTINUOUS))
    assert np.array_equal(step, np.abs(np.diff(points, axis=0)).max(axis=1))
    nan = waypoints.copy()
    nan[4, 2] = np.nan
    below = waypoints.copy()
    below[7, 1] = SPEC_LIMITS.position_lower[1] - 0.01
    jump = waypoints.copy()
    jump[9:, 2] = np.clip(jump[9:, 2] + 0.7, None, SPEC_LIMITS.position_upper[2])
    for bad in (nan, below, jump):
        assert not _check(bad, q0)[0]
    assert not _check(waypoints, q0, max_start_step=1e-6)[0]  # the first step's own bound
    assert not _check(waypoints, q0 + np.where(CONTINUOUS, 6.0, 0.0), winding=2 * np.pi)[0]  # unwrapped past the winding


def test_warm_up_compiles_every_kernel_for_the_types_a_plan_uses_and_counts_no_plan():
    planner = TrajectoryPlanner(SPEC_LIMITS, PlannerSettings(), ValidationSettings())
    seconds = planner.warm_up()
    assert seconds > 0.0 and planner.plans == 0 and planner.fallbacks == 0
    signatures = {name: len(getattr(kernels, name).signatures) for name in KERNELS}
    assert all(count >= 1 for count in signatures.values()), signatures
    for seed in range(6):  # moving and resting starts, both ways of planning
        waypoints, q0, v0 = random_case(seed)
        planner.plan(waypoints, q0, v0)
        TrajectoryPlanner(SPEC_LIMITS, PlannerSettings(sections="ruckig")).plan(list(map(list, waypoints)), q0.tolist(), v0)
    assert {name: len(getattr(kernels, name).signatures) for name in KERNELS} == signatures  # nothing compiled on a goal
    assert planner.plans == 6


def test_without_a_writable_cache_folder_the_kernels_compile_per_process_and_say_so(tmp_path):
    # numba refuses cache=True when none of its cache locators can write; emulate that with a locator list
    # naming none that applies (a read-only install without a home or NUMBA_CACHE_DIR)
    code = (
        "import logging, numba.core.caching as c\n"
        "c.CacheImpl._locator_classes = []\n"
        "logging.basicConfig(level=logging.WARNING)\n"
        "from services.trajectory_planning.planner import TrajectoryPlanner\n"
        "from services.trajectory_planning import kernels\n"
        "assert not kernels.sample._cache.__class__.__name__.endswith('FunctionCache')\n"
        "TrajectoryPlanner().warm_up()\n"
        "print('planned')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "planned" in done.stdout
    assert "compiles in every process" in done.stderr and "NUMBA_CACHE_DIR" in done.stderr


def test_warm_up_keeps_within_tight_step_bounds():
    planner = TrajectoryPlanner(SPEC_LIMITS, PlannerSettings(), ValidationSettings(max_step_rad=0.01, max_start_step_rad=0.01))
    assert planner.warm_up() > 0.0 and planner.plans == 0
