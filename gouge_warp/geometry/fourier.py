"""Fourier grain outlines and the shape descriptors of polygons.

A grain outline is the polar curve

    r(theta) = r0 * (1 + sum_{n>=2} D_n cos(n theta - phi_n)),    D_1 = 0,

with three user-set amplitudes (D_2 elongation, D_3 irregularity, D_8 roughness), two
power-law slopes filling in the rest of the spectrum

    D_n = D_3 (n/3)^beta   for 4 <= n <= 7,
    D_n = D_8 (n/8)^gamma  for 9 <= n <= n_max,

and phases phi_n drawn uniformly in [0, 2 pi) from a seeded generator. The curve is sampled
densely, resampled at a near-uniform arc-length spacing (every vertex is a contact node in the
DEM, so the spacing is a parameter) and scaled so that its area is that of a disc of the
requested equivalent diameter. All D_n = 0 gives a disc through the same code path.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
import shapely

__all__ = [
    "FourierDescriptors",
    "descriptor_stats",
    "grain_outline",
    "polygon_area",
    "polygon_centroid",
    "shape_descriptors",
]

# Bound on the sum of all D_n: r(theta) > 0 whatever the phases, so the outline is
# star-shaped around its centre and the sampled polygon is simple.
MAX_AMPLITUDE_SUM = 1.0


def _check_range(name: str, value: float, lo: float, hi: float) -> None:
    if not (isinstance(value, (int, float, np.integer, np.floating)) and math.isfinite(value)):
        raise ValueError(f"{name} must be a finite number in [{lo}, {hi}], got {value!r}")
    if not lo <= value <= hi:
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")


@dataclass(frozen=True)
class FourierDescriptors:
    """Fourier shape spectrum of a grain outline (all dimensionless).

    Defaults give angular, moderately elongated grains resembling crushed quartz gouge
    (elongation 0.19 +- 0.03, circularity 0.81, convexity 0.94): a visible elongation (D_2 = 0.12),
    an irregular contour with a few blunt corners (D_3 = 0.06 and a slow decay beta = -0.6
    through the modes 4..7 that set the number and strength of the corners) and a rough small
    scale (D_8 = 0.025, gamma = -2: a spectrum with corners decays about as n^-2, a smooth
    pebble's much faster).

    d2: elongation amplitude D_2, in [0, 0.4].
    d3: irregularity amplitude D_3, in [0, 0.3].
    d8: roughness amplitude D_8, in [0, 0.1].
    beta: spectrum slope between modes 3 and 8 (D_n = D_3 (n/3)^beta, n = 4..7), in [-6, 0].
    gamma: spectrum slope beyond mode 8 (D_n = D_8 (n/8)^gamma, n = 9..n_max), in [-6, 0].
    n_max: highest mode, integer in [2, 256]; modes above it are zero.
    """

    d2: float = 0.12
    d3: float = 0.06
    d8: float = 0.025
    beta: float = -0.6
    gamma: float = -2.0
    n_max: int = 40

    def __post_init__(self) -> None:
        _check_range("d2", self.d2, 0.0, 0.4)
        _check_range("d3", self.d3, 0.0, 0.3)
        _check_range("d8", self.d8, 0.0, 0.1)
        _check_range("beta", self.beta, -6.0, 0.0)
        _check_range("gamma", self.gamma, -6.0, 0.0)
        if isinstance(self.n_max, bool) or int(self.n_max) != self.n_max:
            raise ValueError(f"n_max must be an integer in [2, 256], got {self.n_max!r}")
        _check_range("n_max", self.n_max, 2, 256)
        total = float(self.amplitudes().sum())
        if total >= MAX_AMPLITUDE_SUM:
            raise ValueError(
                f"the sum of all D_n (set by d2, d3, d8, beta, gamma, n_max) must be in "
                f"[0, {MAX_AMPLITUDE_SUM}) so that r(theta) stays positive, got {total:.3f}"
            )

    @classmethod
    def disc(cls) -> "FourierDescriptors":
        """All D_n = 0: a circle."""
        return cls(d2=0.0, d3=0.0, d8=0.0)

    @property
    def is_disc(self) -> bool:
        return not self.amplitudes().any()

    def amplitudes(self) -> np.ndarray:
        """D_n for n = 0..n_max (D_0 = D_1 = 0)."""
        n_max = int(self.n_max)
        amp = np.zeros(n_max + 1)
        n = np.arange(n_max + 1, dtype=float)
        if n_max >= 2:
            amp[2] = self.d2
        if n_max >= 3:
            amp[3] = self.d3
        mid = (n >= 4) & (n <= 7)
        amp[mid] = self.d3 * (n[mid] / 3.0) ** self.beta
        if n_max >= 8:
            amp[8] = self.d8
        high = n >= 9
        amp[high] = self.d8 * (n[high] / 8.0) ** self.gamma
        return amp

    def to_dict(self) -> dict:
        return asdict(self)


def polygon_area(xy: np.ndarray) -> float:
    """Signed shoelace area (positive for counter-clockwise), m^2."""
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


def polygon_centroid(xy: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon, m (computed about its first vertex for accuracy)."""
    o = xy[0]
    rel = xy - o
    x, y = rel[:, 0], rel[:, 1]
    xn, yn = np.concatenate([x[1:], x[:1]]), np.concatenate([y[1:], y[:1]])
    cross = x * yn - xn * y
    a = 0.5 * cross.sum()
    return o + np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6.0 * a)


def _resample_closed(curve: np.ndarray, n_vertices: int, start: float = 0.0) -> np.ndarray:
    """n_vertices points at equal arc length along a closed dense polyline."""
    closed = np.vstack([curve, curve[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    targets = (start + np.arange(n_vertices) / n_vertices) * s[-1]
    return np.column_stack(
        [np.interp(targets, s, closed[:, 0]), np.interp(targets, s, closed[:, 1])]
    )


def grain_outline(
    descriptors: FourierDescriptors,
    rng: np.random.Generator,
    *,
    diameter: float,
    spacing: float,
    start_angle: float = 0.0,
    min_vertices: int = 12,
    even: bool = False,
) -> np.ndarray:
    """A CCW polygon (k, 2) sampled from the Fourier outline, centroid at the origin.

    diameter: equivalent diameter sqrt(4 A / pi) of the returned polygon, m.
    spacing: target distance between consecutive vertices along the outline, m.
    start_angle: polar angle of the first vertex (rad); a disc with even=True and
        start_angle = pi/2 has vertices at its top and bottom poles.
    even: round the vertex count to an even number.

    The phases are drawn from rng (n_max + 1 draws, whatever the amplitudes), so the random
    stream does not depend on which modes are zero.
    """
    if not diameter > 0:
        raise ValueError(f"diameter must be > 0 m, got {diameter!r}")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0 m, got {spacing!r}")
    amp = descriptors.amplitudes()
    phases = rng.uniform(0.0, 2.0 * np.pi, size=amp.size)
    est_vertices = max(min_vertices, int(np.pi * diameter / spacing) + 1)
    n_dense = max(4096, 32 * est_vertices)
    theta = start_angle + np.linspace(0.0, 2.0 * np.pi, n_dense, endpoint=False)
    modes = np.nonzero(amp)[0]
    r = np.ones_like(theta)
    if modes.size:
        r += amp[modes] @ np.cos(np.outer(modes, theta) - phases[modes, None])
    dense = np.column_stack([r * np.cos(theta), r * np.sin(theta)])
    scale = np.sqrt(np.pi * diameter**2 / 4.0 / polygon_area(dense))
    perimeter = scale * np.hypot(*np.diff(np.vstack([dense, dense[:1]]), axis=0).T).sum()
    k = max(min_vertices, int(round(perimeter / spacing)))
    if even and k % 2:
        k += 1
    if modes.size:
        xy = _resample_closed(dense, k)
    else:
        # exact circle: vertices on the circle, uniformly spaced
        t = start_angle + 2.0 * np.pi * np.arange(k) / k
        xy = np.column_stack([np.cos(t), np.sin(t)])
    xy -= polygon_centroid(xy)
    xy *= np.sqrt(np.pi * diameter**2 / 4.0 / polygon_area(xy))
    return xy


def _min_width_box(hull_xy: np.ndarray) -> tuple[float, float]:
    """Width W (minimum caliper diameter) of a convex CCW polygon, and its length L measured
    perpendicular to that width: the sides of its minimum-width bounding rectangle."""
    edges = np.concatenate([hull_xy[1:], hull_xy[:1]]) - hull_xy
    t = edges / np.linalg.norm(edges, axis=1)[:, None]
    n = np.column_stack([-t[:, 1], t[:, 0]])
    width = (hull_xy @ n.T).max(axis=0) - (hull_xy @ n.T).min(axis=0)
    k = int(np.argmin(width))
    along = hull_xy @ t[k]
    return float(width[k]), float(along.max() - along.min())


def shape_descriptors(xy: np.ndarray) -> dict:
    """Shape descriptors of a simple polygon (k, 2).

    elongation: 1 - W / L, with W the minimum caliper width and L the length perpendicular
        to it (sides of the minimum-width bounding rectangle); 0 for a disc or a square,
        about 2 D_2 / (1 + D_2) for a pure D_2 outline.
    aspect_ratio: W / L.
    circularity: 4 pi A / P^2 (isoperimetric ratio; 1 for a disc, lower for elongated or
        rough outlines).
    convexity: A / A_hull (solidity; 1 for a convex outline).
    equivalent_diameter: sqrt(4 A / pi), m.
    """
    poly = shapely.Polygon(xy)
    area = poly.area
    hull = shapely.convex_hull(poly)
    hull_xy = np.asarray(hull.exterior.coords)[:-1]
    if shapely.Polygon(hull_xy).exterior.is_ccw is False:
        hull_xy = hull_xy[::-1]
    w, length = _min_width_box(hull_xy)
    return {
        "elongation": 1.0 - w / length,
        "aspect_ratio": w / length,
        "circularity": 4.0 * np.pi * area / poly.length**2,
        "convexity": area / hull.area,
        "equivalent_diameter": float(np.sqrt(4.0 * area / np.pi)),
    }


def descriptor_stats(outlines: list[np.ndarray]) -> dict:
    """Mean, standard deviation, min and max of every shape descriptor over outlines."""
    rows = [shape_descriptors(xy) for xy in outlines]
    stats = {}
    for key in rows[0]:
        v = np.array([r[key] for r in rows])
        stats[key] = {
            "mean": float(v.mean()),
            "std": float(v.std()),
            "min": float(v.min()),
            "max": float(v.max()),
        }
    return stats
