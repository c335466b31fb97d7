"""CoM margin (signed distance of the CoM's ground projection to the support polygon's edge) and falls.

The logged polygon may be degenerate (one foot's edge, a single contact point, collinear points),
where scipy's ConvexHull (qhull) raises; shared.geometry's monotone chain returns the point or
segment instead, and the margin of a degenerate polygon is minus the distance to it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from services.evaluation.report.load import RunLog
from shared.geometry import convex_hull_ccw


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else float(np.clip((p - a) @ ab / denom, 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def signed_margin(point, polygon) -> float:
    """Signed distance [m] from ``point`` (x, y) to the edge of the hull of ``polygon`` (N, 2):
    positive inside, negative outside, NaN for an empty polygon (no foot on the ground)."""
    hull = convex_hull_ccw(polygon)
    p = np.asarray(point, dtype=float)[:2]
    if len(hull) == 0 or not np.all(np.isfinite(p)):
        return float("nan")
    if len(hull) == 1:
        return -float(np.linalg.norm(p - hull[0]))
    edges = list(zip(hull, np.roll(hull, -1, axis=0))) if len(hull) > 2 else [(hull[0], hull[1])]
    dist = min(_segment_distance(p, a, b) for a, b in edges)
    if len(hull) == 2:
        return -dist
    inside = all((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0 for a, b in edges)
    return dist if inside else -dist


def com_margins(run: RunLog) -> np.ndarray:
    """(S,) CoM margin [m] of every logged state (NaN without CoM or polygon)."""
    state = run["nao/state"]
    if not len(state):
        return np.zeros(0)
    return np.array([signed_margin(c, poly) for c, poly in zip(state.com, state.polygon)])


class Fall(NamedTuple):
    """One fall: when the state first said fallen [s from the run's start], its simulation time [s],
    the capture frame it answered (-1 if unknown), for how long [s] and whether the robot got up."""

    time_s: float
    sim_time_s: float
    frame_index: int
    duration_s: float
    recovered: bool


def falls(run: RunLog, frame_of_origin: dict[int, int] | None = None) -> list[Fall]:
    """Falls as rising edges of the state's ``fallen`` flag (a run that starts fallen counts one)."""
    state = run["nao/state"]
    if not len(state):
        return []
    f = state.fallen.astype(np.int8)
    edges = np.diff(np.concatenate([[0], f, [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    t = state.headers.stamp_s - run.t0_s
    lookup = frame_of_origin or {}
    out = []
    for s, e in zip(starts, ends):
        recovered = e < len(f)
        end_t = t[e] if recovered else t[-1]
        origin_ns = int(round(state.headers.origin_s[s] * 1e9))
        out.append(Fall(float(t[s]), float(state.sim_time_s[s]), int(lookup.get(origin_ns, -1)), float(end_t - t[s]), bool(recovered)))
    return out
