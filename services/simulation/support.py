"""Support polygon geometry: counter-clockwise convex hull of foot contact points, area, containment.

The hull is shared.geometry's (Andrew's monotone chain: the support polygon is often degenerate —
one point, or a line when a foot rests on an edge — where scipy's Qhull raises).
"""

from __future__ import annotations

import numpy as np

from shared.geometry import convex_hull_ccw

__all__ = ["convex_hull_ccw", "polygon_area", "signed_distance_inside"]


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
