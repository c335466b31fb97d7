"""Support polygon geometry: counter-clockwise convex hull of foot contact points, area, containment.

Hand-written (Andrew's monotone chain) rather than scipy's Qhull because the support polygon is
often degenerate — one point, or a line when a foot rests on an edge — where Qhull raises.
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


def polygon_area(polygon: np.ndarray) -> float:
    """Signed area [m²] of a polygon (positive when counter-clockwise); 0 for fewer than 3 vertices."""
    p = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if len(p) < 3:
        return 0.0
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def signed_distance_inside(polygon: np.ndarray, point: np.ndarray) -> float:
    """Distance [m] from ``point`` (x, y) to the nearest edge of a convex counter-clockwise polygon.

    Positive inside, negative outside (then the distance to the nearest edge's line, a lower
    bound of the true distance); -inf for fewer than 3 vertices.
    """
    p = np.asarray(polygon, dtype=float).reshape(-1, 2)
    if len(p) < 3:
        return float("-inf")
    q = np.asarray(point, dtype=float)[:2]
    edges = np.roll(p, -1, axis=0) - p
    lengths = np.linalg.norm(edges, axis=1)
    # Inward normal of a counter-clockwise edge (ex, ey) is (-ey, ex).
    inward = np.stack([-edges[:, 1], edges[:, 0]], axis=1) / lengths[:, None]
    return float(np.min(np.sum((q - p) * inward, axis=1)))
