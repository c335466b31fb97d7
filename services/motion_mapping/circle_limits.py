"""Joint limits for angles that live on a circle, without flips at the ±π seam (streaming, with memory).

Seed 2 (§3.2): "angles beyond a joint's limit get the limit". For an angle that GA-LVVJ computes
with a full-circle atan2 (ShoulderPitch, ElbowYaw, HipRoll) and a joint whose range is narrower
than 2π (NAO ShoulderPitch: ±2.0857 rad), a plain clip picks the wrong limit as soon as the
person's angle crosses ±π inside the unreachable gap: an arm swung straight back goes +2.5 → +3.1
→ −3.1 rad, and the clip sends the robot's arm from +2.09 (back) to −2.09 (up) in one frame, a
4.2 rad swing the robot then spends a second on (measured on the DeepMimic dance_a clip). Here the
angle is taken on the circle:

* if some θ + 2πk lies inside [lo, hi], that is the target (so −π/2 + 2π never hides an arm
  raised up);
* otherwise the angle is in the gap (hi, lo + 2π) and the target is the limit it left the range
  through: the limit nearer to where it was, i.e. kept while the angle stays in the gap, and on
  entry the limit on the side of the circular step from the previous angle (the shortest way round,
  as a real joint moves between two 30 Hz frames); with no previous angle, the circularly nearer
  limit.

No library does this (numpy.unwrap needs the whole series and does not know joint ranges), so it
is written here; it is per-frame state over six joints, in Python floats for the streaming path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

_TWO_PI = 2.0 * math.pi


def _wrap(a: float) -> float:
    """a in (-π, π]."""
    return a - _TWO_PI * math.ceil((a - math.pi) / _TWO_PI)


class CircleLimits:
    """Clamp a fixed set of circular angles to their limits, remembering the previous frame.

    Args:
        lo, hi: limits [rad] per angle, each range narrower than 2π.
    """

    def __init__(self, lo: Sequence[float], hi: Sequence[float]) -> None:
        self.lo, self.hi = [float(v) for v in lo], [float(v) for v in hi]
        if len(self.lo) != len(self.hi) or any(not (0 < h - l < _TWO_PI) for l, h in zip(self.lo, self.hi)):
            raise ValueError(f"each range must satisfy 0 < hi - lo < 2π; got lo={self.lo} hi={self.hi}")
        self.reset()

    def reset(self) -> None:
        """Forget the previous frame."""
        self._prev: list[float | None] = [None] * len(self.lo)  # previous raw angle, wrapped
        self._out: list[float | None] = [None] * len(self.lo)  # previous target
        self._gap: list[bool] = [False] * len(self.lo)  # previous raw angle was in the gap

    def __call__(self, angles: Sequence[float]) -> list[float]:
        """Targets [rad] for raw angles [rad] (any branch); NaN passes through and is not remembered."""
        out = []
        for i, a in enumerate(angles):
            if a != a:  # NaN: the chain is held by the mapper
                out.append(a)
                continue
            lo, hi, t = self.lo[i], self.hi[i], _wrap(a)
            inside = None
            for c in (t, t + _TWO_PI, t - _TWO_PI):
                if lo <= c <= hi:
                    inside = c
                    break
            if inside is not None:
                target, gap = inside, False
            elif self._gap[i] and self._out[i] is not None:
                target, gap = self._out[i], True
            elif self._prev[i] is not None:
                target, gap = (hi if _wrap(t - self._prev[i]) > 0 else lo), True
            else:
                beyond_hi, below_lo = (t - hi) % _TWO_PI, (lo - t) % _TWO_PI
                target, gap = (hi if beyond_hi <= below_lo else lo), True
            self._prev[i], self._out[i], self._gap[i] = t, target, gap
            out.append(target)
        return out
