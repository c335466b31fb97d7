"""QP back ends for the balance QP: equality elimination + a persistent, warm-started OSQP, or qpsolvers for comparison.

Why not qpsolvers.solve_qp(solver="osqp") every period: its OSQP interface runs osqp setup on each
call (1.5-3 ms on the 2-core dev machine), which alone breaks the 2 ms budget; and OSQP (ADMM)
needs hundreds of iterations on the raw problem, whose equality rows (fixed feet) and base weights
make it ill-conditioned. Eliminating the equalities (v = v0 + N z, N an orthonormal null-space
basis) leaves a well-conditioned inequality QP that OSQP solves in tens of iterations; the solver
object is kept per problem shape and updated in place (Px, Ax, q, l, u), warm-started from the
previous solution mapped into the new basis.

Soft rows (Problem.soft: G_s v <= h_s + s, s >= 0, cost linear sum(s) + 1/2 quadratic ||s||^2)
become ordinary variables and rows through ``augment``: the qpsolvers back ends always solve that
QP over x = (v, s); the OSQP back end first solves with the soft rows hard (s = 0) and augments only
when that has no solution. Both return x.
"""

from __future__ import annotations

import time
import warnings
from functools import lru_cache
from typing import NamedTuple

import numpy as np
import osqp
import qpsolvers
import scipy.sparse as sp

from shared.errors import SolverError

SOLVERS = ("osqp", "qpsolvers-osqp", "daqp")
"""Back ends: "osqp" (reduced, persistent, the default), "qpsolvers-osqp" (qpsolvers.solve_qp with
OSQP on the full problem, set up every call), "daqp" (qpsolvers' dense active-set solver)."""


class Reduced(NamedTuple):
    """The problem over z with v = v0 + N z: min 1/2 z'Pz + q'z s.t. l <= C z <= u."""

    N: np.ndarray
    v0: np.ndarray
    P: np.ndarray
    q: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray


SLACK_MAX = 10.0
"""Upper bound on each soft row's slack (in the row's units: m/s for the CoM-polygon rows; far beyond
any speed the QP allows, finite so that every back end takes it)."""


def augment(problem):
    """The problem over x = (v, s) with its soft rows made hard rows G_s v - s <= h_s, 0 <= s <= SLACK_MAX
    and the slack penalty added to P and q; a problem without soft rows comes back unchanged."""
    soft = getattr(problem, "soft", None)
    if soft is None:
        return problem
    n, ns = len(problem.q), len(soft.h)
    P = np.zeros((n + ns, n + ns))
    P[:n, :n] = problem.P
    P[n:, n:] = soft.quadratic * np.eye(ns)
    q = np.concatenate([problem.q, np.full(ns, soft.linear)])
    hard = [] if problem.G is None else [np.hstack([problem.G, np.zeros((len(problem.h), ns))])]
    G = np.vstack(hard + [np.hstack([soft.G, -np.eye(ns)])])
    h = np.concatenate(([] if problem.h is None else [problem.h]) + [soft.h])
    A = None if problem.A is None else np.hstack([problem.A, np.zeros((len(problem.b), ns))])
    lb = np.concatenate([problem.lb, np.zeros(ns)])
    ub = np.concatenate([problem.ub, np.full(ns, SLACK_MAX)])
    return type(problem)(P, q, G, h, A, problem.b, lb, ub)


def reduce(problem, tol: float = 1e-9, rows: np.ndarray | None = None) -> Reduced:
    """Eliminate A v = b; G v <= h and the box bounds of the variables in rows (default all) become rows of C.

    Raises:
        SolverError: the equalities are inconsistent (no v satisfies them).
    """
    A, b = problem.A, problem.b
    parts = [x for x in problem if x is not None]
    if not all(np.all(np.isfinite(x)) for x in parts if x is not problem.lb and x is not problem.ub):
        raise SolverError("balance QP has non-finite entries; expected finite P, q, G, h, A, b", problem)
    U, S, Vt = np.linalg.svd(A, full_matrices=True)
    r = int(np.sum(S > tol * max(1.0, S[0])))
    v0 = Vt[:r].T @ ((U[:, :r].T @ b) / S[:r])
    residual = float(np.linalg.norm(A @ v0 - b))
    if residual > 1e-6 * max(1.0, float(np.linalg.norm(b))):
        raise SolverError(f"balance QP equality constraints are inconsistent (residual {residual:.3g}); "
                          "expected A v = b to have a solution", problem)
    N = Vt[r:].T
    Pv0 = problem.P @ v0 + problem.q
    G = problem.G if problem.G is not None else np.zeros((0, len(v0)))
    h = problem.h if problem.h is not None else np.zeros(0)
    sel = slice(None) if rows is None else rows
    C = np.vstack([G @ N, N[sel]])
    lo = np.concatenate([np.full(len(h), -np.inf), (problem.lb - v0)[sel]])
    hi = np.concatenate([h - G @ v0, (problem.ub - v0)[sel]])
    return Reduced(N, v0, N.T @ problem.P @ N, N.T @ Pv0, C, lo, hi)


@lru_cache(maxsize=64)
def _pattern(shape: tuple[int, int], upper: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row indices, column indices and indptr of a csc pattern holding every entry (or the upper triangle)."""
    rows, cols = shape
    per_col = [np.arange(j + 1 if upper else rows) for j in range(cols)]
    indices = np.concatenate(per_col)
    colidx = np.concatenate([np.full(len(r), j) for j, r in enumerate(per_col)])
    indptr = np.concatenate([[0], np.cumsum([len(r) for r in per_col])])
    return indices, colidx, indptr


def _dense_csc(M: np.ndarray, upper: bool = False) -> sp.csc_matrix:
    """csc matrix storing every entry, explicit zeros included, so in-place updates keep the pattern."""
    rows, cols, indptr = _pattern(M.shape, upper)
    return sp.csc_matrix((M[rows, cols], rows, indptr), shape=M.shape)


def _values(M: np.ndarray, upper: bool) -> np.ndarray:
    """Entries of M in the order of _dense_csc's pattern."""
    rows, cols, _ = _pattern(M.shape, upper)
    return M[rows, cols]


class OsqpBackend:
    """Persistent OSQP solvers, one per reduced problem shape (nz, rows)."""

    def __init__(self, eps: float = 1e-5, max_iter: int = 4000, bounded: np.ndarray | None = None) -> None:
        """eps: OSQP's absolute and relative tolerance; bounded: variables whose box bounds are kept
        (the joints; the base twist's are loose). Convergence is checked every 5 iterations (OSQP's
        default 25 wastes up to 24 iterations on the easy, warm-started periods)."""
        self.eps, self.max_iter, self.bounded = eps, max_iter, bounded
        self._solvers: dict[tuple[int, int], osqp.OSQP] = {}
        self.last_iterations = 0

    def solve(self, problem, init: np.ndarray | None, hard_first: bool = True) -> tuple[np.ndarray, str]:
        """x = (v, slacks) of the problem; init: a previous x (ignored if its size differs).

        Soft rows are first tried as hard rows (slacks 0); only if OSQP finds no solution that way
        is the problem solved with the slacks (augment). Why not always with the slacks: the slack
        columns raised OSQP's iterations on the benchmark sequence (p50 15 -> 20, p99 60 -> 148)
        although they are zero in every period there; with an exact penalty both give the same
        solution whenever the hard rows can hold. hard_first=False skips the first try.

        Raises:
            SolverError: inconsistent equalities, or OSQP found no (finite) solution; carries the problem.
        """
        self.last_iterations = 0
        soft = getattr(problem, "soft", None)
        n = len(problem.q)
        if init is not None and len(init) != n + (0 if soft is None else len(soft.h)):
            init = None
        if soft is None:
            return self._solve(problem, problem, self.bounded, init)
        if hard_first:
            hard = type(problem)(problem.P, problem.q, soft.G if problem.G is None else np.vstack([problem.G, soft.G]),
                                 soft.h if problem.h is None else np.concatenate([problem.h, soft.h]),
                                 problem.A, problem.b, problem.lb, problem.ub)
            try:
                x, status = self._solve(hard, problem, self.bounded, None if init is None else init[:n])
                return np.concatenate([x, np.zeros(len(soft.h))]), status
            except SolverError:
                pass
        full = augment(problem)
        rows = None if self.bounded is None else np.concatenate([self.bounded, np.arange(n, len(full.q))])
        x, status = self._solve(full, problem, rows, init)
        return x, f"{status}; soft rows relaxed"

    def _solve(self, problem, original, rows: np.ndarray | None, init: np.ndarray | None) -> tuple[np.ndarray, str]:
        """Solve a problem without soft rows; errors carry ``original``."""
        try:
            red = reduce(problem, rows=rows)
        except SolverError as exc:
            raise SolverError(str(exc), original) from None
        nz, m = red.C.shape[1], red.C.shape[0]
        if nz == 0:
            return red.v0, "solved"
        key = (nz, m)
        solver = self._solvers.get(key)
        if solver is None:
            solver = osqp.OSQP()
            solver.setup(P=_dense_csc(red.P, upper=True), q=red.q, A=_dense_csc(red.C), l=red.l, u=red.u,
                         eps_abs=self.eps, eps_rel=self.eps, max_iter=self.max_iter, polishing=False,
                         verbose=False, warm_starting=True, check_termination=5)
            self._solvers[key] = solver
        else:
            solver.update(q=red.q, l=red.l, u=red.u, Px=_values(red.P, True), Ax=_values(red.C, False))
        if init is not None:
            solver.warm_start(x=red.N.T @ (init - red.v0))
        res = solver.solve(raise_error=False)
        self.last_iterations += int(res.info.iter)
        status = str(res.info.status)
        if res.info.status_val not in (1, 2) or res.x is None or not np.all(np.isfinite(res.x)):
            raise SolverError(f"balance QP (OSQP) found no solution: status {status!r} after "
                              f"{res.info.iter} iterations", original)
        return red.v0 + red.N @ res.x, status


def solve_qpsolvers(problem, solver: str, init: np.ndarray | None, eps: float) -> tuple[np.ndarray, str]:
    """The full problem through qpsolvers (solver "osqp" or "daqp"); setup on every call."""
    name = "osqp" if solver == "qpsolvers-osqp" else solver
    sparse = name == "osqp"
    original, problem = problem, augment(problem)
    if init is not None and len(init) != len(problem.q):
        init = None
    conv = sp.csc_matrix if sparse else (lambda x: x)
    qp = qpsolvers.Problem(conv(problem.P), problem.q, None if problem.G is None else conv(problem.G), problem.h,
                           conv(problem.A), problem.b, problem.lb, problem.ub)
    opts = dict(eps_abs=eps, eps_rel=eps, polishing=False, max_iter=4000) if sparse else {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = qpsolvers.solve_problem(qp, solver=name, initvals=init, **opts)
    if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        why = "; ".join(str(c.message) for c in caught) or "no solution found"
        raise SolverError(f"balance QP (qpsolvers {name}) found no solution: {why}", original)
    return sol.x, "solved"


def timed(fn, *args) -> tuple[np.ndarray, str, float]:
    t0 = time.perf_counter()
    x, status = fn(*args)
    return x, status, time.perf_counter() - t0
