"""Toothed forcing blocks of the shear scene.

Each block is one rigid CCW polygon spanning exactly one period in x, [x0, x0 + period_length]:
a slab of thickness block_thickness behind a flat base line, with symmetric trapezoidal teeth
(base width tooth_base_width, flat crest tooth_tip_width, height tooth_height) on the face
toward the gouge, one every tooth_spacing. The face profile is periodic, so the block's left
and right sides (at x0 and x1) have the same height and join the neighbouring image seamlessly;
a tooth that crosses the seam is cut there and continues in the image.

Default placement: the bottom block's tooth centres are at x0 + (k + 1/4) tooth_spacing, the
top block's at x0 + (k + 3/4) tooth_spacing, so the teeth of the two blocks interleave and,
with tooth_base_width <= tooth_spacing / 2, no tooth crosses the seam.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["ToothProfile", "toothed_block"]


def _positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        rng = "[0, inf)" if allow_zero else "(0, inf)"
        raise ValueError(f"{name} must be in {rng} m, got {value!r}")


@dataclass(frozen=True)
class ToothProfile:
    """Trapezoidal tooth train (all lengths m).

    tooth_height: height of a tooth above the block's base line, >= 0.
    tooth_spacing: distance between neighbouring teeth, > 0.
    tooth_base_width: width of a tooth at the base line, in (0, tooth_spacing].
    tooth_tip_width: width of the flat crest, in [0, tooth_base_width] (0: triangle).
    """

    tooth_height: float = 1e-3
    tooth_spacing: float = 2e-3
    tooth_base_width: float = 1e-3
    tooth_tip_width: float = 0.2e-3

    def __post_init__(self) -> None:
        _positive("tooth_height", self.tooth_height, allow_zero=True)
        _positive("tooth_spacing", self.tooth_spacing)
        _positive("tooth_base_width", self.tooth_base_width)
        _positive("tooth_tip_width", self.tooth_tip_width, allow_zero=True)
        if self.tooth_base_width > self.tooth_spacing:
            raise ValueError(
                f"tooth_base_width must be in (0, tooth_spacing = {self.tooth_spacing}] m, "
                f"got {self.tooth_base_width}"
            )
        if self.tooth_tip_width > self.tooth_base_width:
            raise ValueError(
                f"tooth_tip_width must be in [0, tooth_base_width = {self.tooth_base_width}] m, "
                f"got {self.tooth_tip_width}"
            )

    @property
    def tooth_area(self) -> float:
        """Area of one tooth above the base line, m^2 (per unit depth)."""
        return 0.5 * self.tooth_height * (self.tooth_base_width + self.tooth_tip_width)

    def teeth_per_period(self, period_length: float) -> int:
        n = period_length / self.tooth_spacing
        if abs(n - round(n)) > 1e-9 * max(1.0, n) or round(n) < 1:
            raise ValueError(
                f"period_length ({period_length} m) must be a positive integer multiple of "
                f"tooth_spacing ({self.tooth_spacing} m)"
            )
        return int(round(n))

    def height(self, x: np.ndarray, centre: float) -> np.ndarray:
        """Tooth height above the base line at x, for teeth centred at centre + k spacing."""
        s = self.tooth_spacing
        u = np.abs((np.asarray(x, dtype=float) - centre + 0.5 * s) % s - 0.5 * s)
        half_b, half_t = 0.5 * self.tooth_base_width, 0.5 * self.tooth_tip_width
        if self.tooth_height == 0:
            return np.zeros_like(u)
        flank = np.clip((half_b - u) / max(half_b - half_t, 1e-300), 0.0, 1.0)
        return self.tooth_height * np.where(u <= half_t, 1.0, flank)

    def face(self, x_start: float, length: float, centre: float) -> np.ndarray:
        """Face profile (m, 2): (x, height) at the breakpoints in [x_start, x_start + length]."""
        s = self.tooth_spacing
        half_b, half_t = 0.5 * self.tooth_base_width, 0.5 * self.tooth_tip_width
        k0 = math.floor((x_start - centre) / s) - 1
        k1 = math.ceil((x_start + length - centre) / s) + 1
        xs = [x_start, x_start + length]
        if self.tooth_height > 0:
            for k in range(k0, k1 + 1):
                c = centre + k * s
                xs += [c - half_b, c - half_t, c + half_t, c + half_b]
        xs = np.array(sorted(x for x in xs if x_start <= x <= x_start + length))
        keep = np.concatenate([[True], np.diff(xs) > 1e-9 * s])
        xs = xs[keep]
        xs[-1] = x_start + length
        prof = np.column_stack([xs, self.height(xs, centre)])
        return _drop_collinear(prof)

    def to_dict(self) -> dict:
        return asdict(self)


def _drop_collinear(pts: np.ndarray) -> np.ndarray:
    """Drop interior points of an open polyline lying on the line of their neighbours."""
    keep = [0]
    for i in range(1, len(pts) - 1):
        a, b, c = pts[keep[-1]], pts[i], pts[i + 1]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) > 1e-12 * np.hypot(*(b - a)) * np.hypot(*(c - b)):
            keep.append(i)
    keep.append(len(pts) - 1)
    return pts[keep]


def toothed_block(
    profile: ToothProfile,
    *,
    x0: float,
    period_length: float,
    base_y: float,
    facing: str,
    block_thickness: float,
    tooth_centre: float,
    n_periods: int = 1,
) -> np.ndarray:
    """CCW polygon (k, 2) of a toothed block spanning [x0, x0 + n_periods * period_length].

    facing: "up" (bottom block: teeth rise above base_y, slab below it) or "down" (top block:
        teeth hang below base_y, slab above it).
    tooth_centre: x of one tooth's centre line (the others follow every tooth_spacing).
    n_periods: periods covered (1 for the scene's wall; more for packing checks near the seam).
    """
    _positive("block_thickness", block_thickness)
    profile.teeth_per_period(period_length)
    length = n_periods * period_length
    face = profile.face(x0, length, tooth_centre)
    if facing == "up":
        top = np.column_stack([face[:, 0], base_y + face[:, 1]])[::-1]  # right to left
        poly = np.vstack([[[x0, base_y - block_thickness], [x0 + length, base_y - block_thickness]], top])
    elif facing == "down":
        bottom = np.column_stack([face[:, 0], base_y - face[:, 1]])  # left to right
        poly = np.vstack([bottom, [[x0 + length, base_y + block_thickness], [x0, base_y + block_thickness]]])
    else:
        raise ValueError(f"facing must be 'up' or 'down', got {facing!r}")
    return np.ascontiguousarray(poly, dtype=np.float64)
