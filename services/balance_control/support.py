"""Support modes, feet frames and the support polygon of a mode (convex hull of the soles), shrunk by a margin."""

from __future__ import annotations

import enum
import math
from typing import NamedTuple

import mujoco
import numpy as np

from shared.errors import ModelError
from shared.geometry import convex_hull_ccw


class Mode(str, enum.Enum):
    """Requested support mode; LEFT = standing on the left foot (the right one free)."""

    DOUBLE = "double"
    LEFT = "left"
    RIGHT = "right"
    WALKING = "walking"


_ALIASES = {"single_left": Mode.LEFT, "single_right": Mode.RIGHT}


def parse_mode(mode: object) -> Mode:
    """A Mode from a Mode, the message names ("double", "left", "right", "walking") or the mapper's
    enum values ("single_left", "single_right").

    Raises:
        ModelError: an unknown mode name.
    """
    if isinstance(mode, Mode):
        return mode
    name = getattr(mode, "value", mode)
    if isinstance(name, str):
        name = name.lower()
        if name in _ALIASES:
            return _ALIASES[name]
        try:
            return Mode(name)
        except ValueError:
            pass
    valid = [m.value for m in Mode] + list(_ALIASES)
    raise ModelError(f"unknown support mode {mode!r}; valid modes are: {', '.join(valid)}")


SIDES = ("left", "right")
"""Foot sides, in the order the feet appear in every per-foot tuple."""


def other(side: str) -> str:
    """The other foot."""
    return "right" if side == "left" else "left"


class FootPose(NamedTuple):
    """A sole frame in the world: position [m] of the sole point under the ankle and rotation matrix."""

    position: np.ndarray
    rotation: np.ndarray

    @property
    def yaw(self) -> float:
        """Heading of the foot's x axis about the world z axis [rad]."""
        return float(np.arctan2(self.rotation[1, 0], self.rotation[0, 0]))


class Polygon(NamedTuple):
    """A convex polygon as half-planes normals @ p <= offsets (unit outward normals), plus its vertices (ccw)."""

    vertices: np.ndarray
    normals: np.ndarray
    offsets: np.ndarray

    def shrunk(self, margin: float) -> "Polygon":
        """The same polygon with every edge moved inward by margin [m] (vertices kept for drawing)."""
        return Polygon(self.vertices, self.normals, self.offsets - margin)

    def distance_inside(self, point: np.ndarray) -> float:
        """Signed distance [m] of a ground point to the nearest edge line: > 0 inside, < 0 outside."""
        return float(np.min(self.offsets - self.normals @ np.asarray(point, dtype=float)[:2]))

    def centroid(self) -> np.ndarray:
        """Mean of the vertices [m] (inside the polygon since it is convex)."""
        return self.vertices.mean(axis=0)


def polygon_from_points(points: np.ndarray) -> Polygon:
    """Convex hull of ground points (k, 2) as a Polygon (edges in counter-clockwise order).

    Raises:
        ModelError: the points span no area (fewer than three off one line).
    """
    vertices = convex_hull_ccw(points)
    if len(vertices) < 3:
        raise ModelError(f"support polygon of {len(np.atleast_2d(points))} points spans no area: hull {vertices.tolist()}")
    v = vertices.tolist()  # plain floats for the few edges: numpy's per-call cost outweighed the arithmetic
    rows = []
    for (x0, y0), (x1, y1) in zip(v, v[1:] + v[:1]):
        length = math.hypot(x1 - x0, y1 - y0)
        nx, ny = (y1 - y0) / length, (x0 - x1) / length  # outward for a counter-clockwise edge
        rows.append((nx, ny, nx * x0 + ny * y0))
    table = np.array(rows)
    return Polygon(vertices, table[:, :2], table[:, 2])


class Feet:
    """Sole sites and sole boxes of the NAO model, read from one MjData (after mj_kinematics)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        try:
            self.site = {s: model.site(f"{s[0]}_foot").id for s in SIDES}
            self.sole = {s: model.geom(f"{s[0]}_sole").id for s in SIDES}
        except KeyError as exc:
            raise ModelError(f"NAO model lacks the sole site/geom {exc}; expected l_foot, r_foot, l_sole, r_sole") from exc
        self.model = model
        signs = np.array([[1, 1], [1, -1], [-1, -1], [-1, 1]], dtype=float)
        self._corners = {
            s: np.column_stack([signs * model.geom_size[g, :2], -np.full(4, model.geom_size[g, 2])])
            for s, g in self.sole.items()
        }

    def pose(self, data: mujoco.MjData, side: str) -> FootPose:
        """The sole frame of one foot."""
        i = self.site[side]
        return FootPose(data.site_xpos[i].copy(), data.site_xmat[i].reshape(3, 3).copy())

    def sole_center(self, data: mujoco.MjData, side: str) -> np.ndarray:
        """Centre of the sole's bottom face in the world [m]."""
        g = self.sole[side]
        return data.geom_xpos[g] - data.geom_xmat[g].reshape(3, 3)[:, 2] * self.model.geom_size[g, 2]

    def sole_offset(self, side: str) -> np.ndarray:
        """Sole-box centre relative to the sole site, in the foot frame [m] (x, y)."""
        g = self.sole[side]
        site = self.site[side]
        return (self.model.geom_pos[g] - self.model.site_pos[site])[:2].copy()

    def corners(self, data: mujoco.MjData, side: str) -> np.ndarray:
        """The four bottom corners of a sole box in the world, (4, 3) [m]."""
        g = self.sole[side]
        return data.geom_xpos[g] + self._corners[side] @ data.geom_xmat[g].reshape(3, 3).T

    def polygon(self, data: mujoco.MjData, sides: tuple[str, ...]) -> Polygon:
        """Support polygon of the given feet: convex hull of their sole corners on the ground."""
        pts = np.vstack([self.corners(data, s)[:, :2] for s in sides])
        return polygon_from_points(pts)


def support_sides(mode: Mode) -> tuple[str, ...]:
    """Feet that carry the robot in a mode (walking starts and ends on both)."""
    return {Mode.LEFT: ("left",), Mode.RIGHT: ("right",)}.get(mode, SIDES)
