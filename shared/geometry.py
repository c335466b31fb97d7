"""Plane geometry the services share: the convex hull of a handful of ground points.

Hand-written (Andrew's monotone chain on Python floats) rather than scipy's ConvexHull (qhull):
support polygons are often degenerate — one contact point, or a segment when a foot rests on an
edge — where qhull raises, and for the 4-8 sole corners of a support polygon qhull's set-up alone
cost ~0.1 ms of balance-control's every control period; this takes ~10 µs.
"""

from __future__ import annotations

import numpy as np


def _cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def convex_hull_ccw(points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Convex hull of 2-D points, counter-clockwise, without repeated or collinear vertices.

    Args:
        points: (N, 2) or more columns (only x, y are used) [m].
        tol: cross products below this count as collinear [m²].

    Returns:
        (M, 2) hull vertices, M ≤ N: empty for no points, one point, the two ends of a segment,
        or a counter-clockwise polygon starting at the lowest-x (then lowest-y) vertex.
    """
    arr = np.asarray(points, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 2))
    # Plain floats: for the handful of contact points per foot this is ~10x faster than numpy.
    pts = sorted(set(map(tuple, np.atleast_2d(arr)[:, :2].tolist())))
    if len(pts) <= 2:
        return np.array(pts, dtype=float)
    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= tol:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= tol:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)  # all collinear: the two ends
