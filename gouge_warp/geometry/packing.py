"""Dense, non-overlapping packings of polygonal grains: inflate and relax.

Method (docs/geometry.md has the discussion and the measured solid fractions):
1. The grains (fixed shapes and sizes from the target size distribution, body frame) start
   shrunk by a common factor s0 (solid fraction ~0.3) at random positions and orientations in
   the *final* container (random sequential addition, largest first, exact polygon tests).
2. Inflate and relax. Each iteration computes every overlap (grain-grain and grain-wall, exact
   polygon intersections from shapely, minimum image across a periodic seam) and moves the
   grains apart: each overlap region gives a normal (its thin direction, from its second
   moments) and a depth (area / length), and both grains move by half the depth along it (a
   wall does not move), with the matching rotation from the lever arm. When the largest
   overlap is small, all grains grow a little (s -> s (1 + growth)), until s = 1.
   Growing everywhere at once needs no free volume to travel through the packing, which is
   what makes compression by a moving wall slow.
3. At s = 1 the relaxation goes on until no two polygons are closer than `gap`. A layer whose
   grains cannot be freed at the requested thickness (a jammed packing) has its top block
   raised by small steps until they can: the reached thickness and solid fraction are
   reported. A box that cannot hold the grains raises ValueError.
The overlaps are taken between polygons inflated by about `gap`, and at full size any pair (or
grain and wall) still closer than `gap` is pushed apart along its shortest connecting line; the
result is checked exactly (shapely.dwithin) before it is returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.special import ndtri

from .fourier import polygon_area
from .teeth import ToothProfile, toothed_block

__all__ = ["BoxContainer", "LayerContainer", "Packing", "lognormal_diameters", "pack_grains"]


def lognormal_diameters(
    n: int, d50: float, size_spread: float, rng: np.random.Generator
) -> np.ndarray:
    """n equivalent diameters (m) from a log-normal distribution.

    size_spread: standard deviation of ln(D) (0: all equal), in [0, 1].
    d50: the area-weighted (sieve, "mass") median of the returned set, honoured exactly: the
        draws are scaled so that half of the solid area is in grains smaller than d50.
    Draws are stratified (one per quantile band, random within it) so that small sets follow
    the distribution closely; the order is shuffled.
    """
    if n < 1:
        raise ValueError(f"n_grains must be >= 1, got {n}")
    if not (math.isfinite(size_spread) and 0.0 <= size_spread <= 1.0):
        raise ValueError(f"size_spread must be in [0, 1] (std of ln D), got {size_spread!r}")
    q = (np.arange(n) + rng.uniform(0.0, 1.0, size=n)) / n
    d = np.exp(size_spread * ndtri(q))
    rng.shuffle(d)
    order = np.argsort(d, kind="stable")
    area = d[order] ** 2
    mid = (np.cumsum(area) - 0.5 * area) / area.sum()
    realised = float(np.interp(0.5, mid, d[order]))
    return d * (d50 / realised)


@dataclass
class BoxContainer:
    """The box [x0, x1] x [y0, y1] with rigid walls, or periodic in x (walls at y0 and y1)."""

    x0: float
    x1: float
    y0: float
    y1: float
    periodic_x: bool = False
    wall_thickness: float | None = None

    def __post_init__(self) -> None:
        if not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError("the box must have x1 > x0 and y1 > y0")
        t = self.wall_thickness or 0.5 * max(self.x1 - self.x0, self.y1 - self.y0)
        w, h = self.x1 - self.x0, self.y1 - self.y0
        if self.periodic_x:
            xa, xb = self.x0 - w, self.x1 + w
            walls = [shapely.box(xa, self.y0 - t, xb, self.y0), shapely.box(xa, self.y1, xb, self.y1 + t)]
        else:
            walls = [
                shapely.box(self.x0 - t, self.y0 - t, self.x1 + t, self.y0),
                shapely.box(self.x0 - t, self.y1, self.x1 + t, self.y1 + t),
                shapely.box(self.x0 - t, self.y0, self.x0, self.y1),
                shapely.box(self.x1, self.y0, self.x1 + t, self.y1),
            ]
        self._walls = np.array(walls, dtype=object)
        shapely.prepare(self._walls)
        self._h = h

    @property
    def period(self) -> float | None:
        return self.x1 - self.x0 if self.periodic_x else None

    @property
    def free_area(self) -> float:
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def walls(self) -> np.ndarray:
        return self._walls

    def random_position(self, rng: np.random.Generator, margin: float) -> np.ndarray:
        m = min(margin, 0.45 * (self.y1 - self.y0))
        if self.periodic_x:
            return np.array([rng.uniform(self.x0, self.x1), rng.uniform(self.y0 + m, self.y1 - m)])
        mx = min(margin, 0.45 * (self.x1 - self.x0))
        return np.array([rng.uniform(self.x0 + mx, self.x1 - mx), rng.uniform(self.y0 + m, self.y1 - m)])

    def raise_top(self, fraction: float) -> bool:
        """A box keeps its size: jammed grains cannot be packed into it."""
        return False


@dataclass
class LayerContainer:
    """A periodic-in-x layer between two toothed blocks.

    The bottom block's base line is at y0; the top block's base line is at
    y0 + thickness + teeth_area / period_length, so that `thickness` is the mean free thickness
    (free area between the blocks / period_length).
    """

    x0: float
    period_length: float
    y0: float
    thickness: float
    profile: ToothProfile
    block_thickness: float
    bottom_tooth_centre: float
    top_tooth_centre: float
    periodic_x = True
    _walls: np.ndarray = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self._build()

    @property
    def period(self) -> float:
        return self.period_length

    @property
    def teeth_area(self) -> float:
        """Area of the teeth of both blocks within one period, m^2."""
        return 2 * self.profile.teeth_per_period(self.period_length) * self.profile.tooth_area

    @property
    def top_base_y(self) -> float:
        return self.y0 + self.thickness + self.teeth_area / self.period_length

    @property
    def free_area(self) -> float:
        return self.thickness * self.period_length

    def _block(self, base_y: float, facing: str, centre: float):
        return shapely.Polygon(
            toothed_block(
                self.profile,
                x0=self.x0 - self.period_length,
                period_length=self.period_length,
                base_y=base_y,
                facing=facing,
                block_thickness=self.block_thickness,
                tooth_centre=centre,
                n_periods=3,
            )
        )

    def _build(self) -> None:
        self._walls = np.array(
            [
                self._block(self.y0, "up", self.bottom_tooth_centre),
                self._block(self.top_base_y, "down", self.top_tooth_centre),
            ],
            dtype=object,
        )
        shapely.prepare(self._walls)

    def walls(self) -> np.ndarray:
        return self._walls

    def random_position(self, rng: np.random.Generator, margin: float) -> np.ndarray:
        m = min(margin, 0.45 * (self.top_base_y - self.y0))
        return np.array(
            [rng.uniform(self.x0, self.x0 + self.period_length), rng.uniform(self.y0 + m, self.top_base_y - m)]
        )

    def raise_top(self, fraction: float) -> bool:
        self.thickness *= 1.0 + fraction
        self._build()
        return True


@dataclass
class Packing:
    """Result of pack_grains.

    positions: (N, 2) world position of each grain's body origin (its centroid), m; in a
        periodic container x is wrapped into [x0, x0 + period).
    angles: (N,) rotation of each grain from its body frame, rad.
    solid_fraction: grain area / free area of the (final) container.
    reached_target: False when a layer had to be thickened to free a jammed packing.
    info: iterations, the final and requested thickness of a layer, ...
    """

    positions: np.ndarray
    angles: np.ndarray
    solid_fraction: float
    reached_target: bool
    info: dict

    def outlines(self, bodies: list[np.ndarray]) -> list[np.ndarray]:
        return [_place(b, p, a) for b, p, a in zip(bodies, self.positions, self.angles)]


def _place(body: np.ndarray, pos: np.ndarray, ang: float, scale: float = 1.0) -> np.ndarray:
    c, s = math.cos(ang), math.sin(ang)
    return (scale * body) @ np.array([[c, s], [-s, c]]) + pos


def _moments(parts: np.ndarray):
    """Area, centroid, unit normal (thin direction) and depth of each polygon in parts."""
    coords, idx = shapely.get_coordinates(shapely.get_exterior_ring(parts), return_index=True)
    # edges between consecutive coordinates of the same ring (rings are closed)
    same = idx[1:] == idx[:-1]
    x0, y0 = coords[:-1][same].T
    x1, y1 = coords[1:][same].T
    ring = idx[:-1][same]
    n = len(parts)
    cross = x0 * y1 - x1 * y0

    def acc(v):
        return np.bincount(ring, weights=v, minlength=n)

    a = acc(cross) / 2.0
    sa = np.where(a == 0, 1.0, a)
    cx = acc((x0 + x1) * cross) / (6.0 * sa)
    cy = acc((y0 + y1) * cross) / (6.0 * sa)
    ixx = acc((x0 * x0 + x0 * x1 + x1 * x1) * cross) / (12.0 * sa) - cx * cx
    iyy = acc((y0 * y0 + y0 * y1 + y1 * y1) * cross) / (12.0 * sa) - cy * cy
    ixy = acc((x0 * y1 + 2 * x0 * y0 + 2 * x1 * y1 + x1 * y0) * cross) / (24.0 * sa) - cx * cy
    # eigen-decomposition of the 2x2 covariance [[ixx, ixy], [ixy, iyy]]
    half_tr = 0.5 * (ixx + iyy)
    disc = np.sqrt(np.maximum(0.25 * (ixx - iyy) ** 2 + ixy**2, 0.0))
    lam_max = half_tr + disc
    # tangent = eigenvector of lam_max; normal = its perpendicular
    tx, ty = ixy, lam_max - ixx
    flat = np.hypot(tx, ty) < 1e-300
    tx = np.where(flat, np.where(ixx >= iyy, 1.0, 0.0), tx)
    ty = np.where(flat, np.where(ixx >= iyy, 0.0, 1.0), ty)
    norm = np.hypot(tx, ty)
    nx, ny = -ty / norm, tx / norm
    length = np.sqrt(12.0 * np.maximum(lam_max, 0.0))
    depth = np.abs(a) / np.maximum(length, np.sqrt(np.abs(a)) + 1e-300)
    return np.abs(a), np.column_stack([cx, cy]), np.column_stack([nx, ny]), depth


class _Relaxer:
    def __init__(self, bodies, container, rng, gap):
        self.bodies = [np.asarray(b, dtype=np.float64) for b in bodies]
        self.n = len(self.bodies)
        self.radius = np.array([np.hypot(*b.T).max() for b in self.bodies])
        self.size = np.array([math.sqrt(4.0 * polygon_area(b) / math.pi) for b in self.bodies])
        self.gyration2 = np.array([np.mean((b**2).sum(1)) for b in self.bodies])
        self.container = container
        self.period = container.period
        self.rng = rng
        self.gap = gap
        self.pos = np.zeros((self.n, 2))
        self.ang = np.zeros(self.n)

    def _polys(self, scale: float, inflate: float) -> tuple[list[np.ndarray], np.ndarray]:
        """World polygons at the current poses; each scaled so that its outline moves out by
        about `inflate`."""
        verts = [
            _place(b, p, a, scale * (1.0 + inflate / (0.5 * d)))
            for b, p, a, d in zip(self.bodies, self.pos, self.ang, self.size * scale)
        ]
        return verts, np.array([shapely.polygons(v) for v in verts], dtype=object)

    def _pairs(self, scale: float, reach_extra: float):
        diff = self.pos[:, None, :] - self.pos[None, :, :]
        if self.period is not None:
            diff[..., 0] -= self.period * np.round(diff[..., 0] / self.period)
        dist = np.hypot(diff[..., 0], diff[..., 1])
        reach = scale * (self.radius[:, None] + self.radius[None, :]) + reach_extra
        ii, jj = np.nonzero(np.triu(dist < reach, 1))
        shift = (self.pos[ii, 0] - self.pos[jj, 0]) - diff[ii, jj, 0]  # image offset of j
        return ii, jj, shift

    def _shifted(self, verts, polys, jj, shift):
        return np.array(
            [polys[j] if s == 0 else shapely.polygons(verts[j] + [s, 0.0]) for j, s in zip(jj, shift)],
            dtype=object,
        )

    def _wrap(self) -> None:
        if self.period is not None:
            x0 = self.container.x0
            self.pos[:, 0] = x0 + (self.pos[:, 0] - x0) % self.period

    # ----------------------------------------------------------------------------------------
    def place(self, scale: float, max_tries: int = 2000) -> None:
        """Random sequential addition of the shrunk grains, largest first."""
        polys = np.empty(self.n, dtype=object)
        placed = []
        walls = self.container.walls()
        for i in np.argsort(-self.size, kind="stable"):
            for _ in range(max_tries):
                p = self.container.random_position(self.rng, scale * self.radius[i])
                a = self.rng.uniform(0.0, 2.0 * math.pi)
                v = _place(self.bodies[i], p, a, scale)
                poly = shapely.polygons(v)
                if shapely.dwithin(walls, poly, self.gap).any():
                    continue
                ok = True
                if placed:
                    idx = np.array(placed)
                    dx = self.pos[idx, 0] - p[0]
                    off = np.zeros(len(idx)) if self.period is None else -self.period * np.round(dx / self.period)
                    d = np.hypot(dx + off, self.pos[idx, 1] - p[1])
                    near = d < scale * (self.radius[idx] + self.radius[i]) + self.gap
                    for s in np.unique(off[near]):
                        sel = idx[near & (off == s)]
                        test = poly if s == 0 else shapely.polygons(v - [s, 0.0])
                        if shapely.dwithin(test, polys[sel], self.gap).any():
                            ok = False
                            break
                if ok:
                    self.pos[i], self.ang[i], polys[i] = p, a, poly
                    placed.append(i)
                    break
            else:
                raise ValueError(
                    "could not place the grains even at a low solid fraction: the container "
                    "is too small for the largest grains"
                )

    def step(self, scale: float, inflate: float, relax: float = 0.8) -> float:
        """One relaxation iteration; returns the largest overlap depth (m)."""
        verts, polys = self._polys(scale, inflate)
        disp = np.zeros((self.n, 2))
        rot = np.zeros(self.n)
        max_depth = 0.0
        ii, jj, shift = self._pairs(scale, 4.0 * inflate)
        if len(ii):
            other = self._shifted(verts, polys, jj, shift)
            touch = shapely.intersects(polys[ii], other)
            ii, jj, shift, other = ii[touch], jj[touch], shift[touch], other[touch]
        if len(ii):
            inter = shapely.intersection(polys[ii], other)
            parts, owner = shapely.get_parts(inter, return_index=True)
            keep = shapely.get_type_id(parts) == 3
            parts, owner = parts[keep], owner[keep]
            if len(parts):
                area, cen, nrm, depth = _moments(parts)
                i, j = ii[owner], jj[owner]
                cj = self.pos[j] + np.column_stack([shift[owner], np.zeros(len(owner))])
                flip = ((self.pos[i] - cj) * nrm).sum(1) < 0
                nrm[flip] *= -1.0
                push = 0.5 * relax * (depth + self.gap)[:, None] * nrm
                np.add.at(disp, i, push)
                np.add.at(disp, j, -push)
                np.add.at(rot, i, _cross(cen - self.pos[i], push) / (scale**2 * self.gyration2[i]))
                np.add.at(rot, j, _cross(cen - cj, -push) / (scale**2 * self.gyration2[j]))
                max_depth = float(depth.max())
        walls = self.container.walls()
        gi, wi = shapely.STRtree(walls).query(polys, predicate="intersects")
        if len(gi):
            inter = shapely.intersection(polys[gi], walls[wi])
            parts, owner = shapely.get_parts(inter, return_index=True)
            keep = shapely.get_type_id(parts) == 3
            parts, owner = parts[keep], owner[keep]
            if len(parts):
                area, cen, nrm, depth = _moments(parts)
                g = gi[owner]
                flip = ((self.pos[g] - cen) * nrm).sum(1) < 0
                nrm[flip] *= -1.0
                push = relax * (depth + self.gap)[:, None] * nrm
                np.add.at(disp, g, push)
                np.add.at(rot, g, _cross(cen - self.pos[g], push) / (scale**2 * self.gyration2[g]))
                max_depth = max(max_depth, float(depth.max()))
        if scale == 1.0 and max_depth == 0.0:
            max_depth = self._push_near(disp)
        cap = 0.05 * scale * self.size
        mag = np.hypot(disp[:, 0], disp[:, 1])
        disp *= np.minimum(1.0, cap / np.maximum(mag, 1e-300))[:, None]
        self.pos += disp
        self.ang += np.clip(0.5 * rot, -0.05, 0.05)
        self._wrap()
        return max_depth

    def _push_near(self, disp: np.ndarray) -> float:
        """Separate full-size grains closer than gap (to each other or to a wall) along their
        shortest connecting line; returns the largest shortfall (m)."""
        verts, polys = self._polys(1.0, 0.0)
        worst = 0.0
        ii, jj, shift = self._pairs(1.0, self.gap)
        if len(ii):
            other = self._shifted(verts, polys, jj, shift)
            near = shapely.dwithin(polys[ii], other, self.gap)
            if near.any():
                ii, jj, other = ii[near], jj[near], other[near]
                line = shapely.get_coordinates(shapely.shortest_line(polys[ii], other)).reshape(-1, 2, 2)
                d = line[:, 0] - line[:, 1]  # from j to i
                dist = np.hypot(d[:, 0], d[:, 1])
                u = d / np.maximum(dist, 1e-300)[:, None]
                push = 0.5 * (self.gap - dist + 0.25 * self.gap)[:, None] * u
                np.add.at(disp, ii, push)
                np.add.at(disp, jj, -push)
                worst = float((self.gap - dist).max())
        walls = self.container.walls()
        gi, wi = shapely.STRtree(walls).query(polys, predicate="dwithin", distance=self.gap)
        if len(gi):
            line = shapely.get_coordinates(shapely.shortest_line(polys[gi], walls[wi])).reshape(-1, 2, 2)
            d = line[:, 0] - line[:, 1]  # from the wall to the grain
            dist = np.hypot(d[:, 0], d[:, 1])
            u = d / np.maximum(dist, 1e-300)[:, None]
            np.add.at(disp, gi, (self.gap - dist + 0.25 * self.gap)[:, None] * u)
            worst = max(worst, float((self.gap - dist).max()))
        return worst

    def clear(self, gap: float) -> bool:
        """Exact check at full size: every pair and every wall at least gap apart."""
        verts, polys = self._polys(1.0, 0.0)
        if shapely.dwithin(self.container.walls()[:, None], polys[None, :], gap).any():
            return False
        ii, jj, shift = self._pairs(1.0, gap)
        if not len(ii):
            return True
        return not shapely.dwithin(polys[ii], self._shifted(verts, polys, jj, shift), gap).any()


def _cross(r: np.ndarray, f: np.ndarray) -> np.ndarray:
    return r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0]


def pack_grains(
    bodies: list[np.ndarray],
    container: BoxContainer | LayerContainer,
    rng: np.random.Generator,
    *,
    gap: float,
    start_fraction: float = 0.3,
    growth: float = 0.005,
    grow_overlap: float = 0.01,
    max_iterations: int = 6000,
    jam_iterations: int = 300,
    thicken: float = 0.01,
) -> Packing:
    """Pack grains (body-frame CCW outlines, centroid at the origin) into a container.

    gap: smallest clearance kept between grains and between grains and walls, m.
    start_fraction: solid fraction of the random start (grains shrunk to reach it).
    growth: relative growth per iteration while the overlaps are small.
    grow_overlap: largest overlap depth (fraction of the mean grain size) that still lets the
        grains grow.
    max_iterations: iteration budget (ValueError when exhausted).
    jam_iterations: iterations without growth (or, at full size, without freeing every
        overlap) before a layer is thickened by the fraction `thicken` (a box raises
        ValueError instead).
    """
    if not bodies:
        raise ValueError("n_grains must be >= 1")
    grain_area = float(sum(polygon_area(b) for b in bodies))
    requested_area = container.free_area
    relaxer = _Relaxer(bodies, container, rng, gap)
    scale = min(1.0, math.sqrt(start_fraction * requested_area / grain_area))
    relaxer.place(scale)
    mean_size = float(relaxer.size.mean())
    inflate = gap  # relax polygons pushed out by `gap` (each), so real ones keep >= gap
    small = grow_overlap * mean_size
    it, stalled, n_thicken = 0, 0, 0
    while True:
        it += 1
        if it > max_iterations:
            raise ValueError(
                f"packing did not converge in {max_iterations} iterations (solid fraction "
                f"{grain_area / container.free_area:.3f}); lower n_grains or the grain size"
            )
        depth = relaxer.step(scale, inflate)
        if scale < 1.0 and depth < small:
            scale, stalled = min(1.0, scale * (1.0 + growth)), 0
        elif scale == 1.0 and depth == 0.0 and relaxer.clear(gap):
            break
        else:
            stalled += 1
        if stalled >= jam_iterations:
            if not container.raise_top(thicken):
                raise ValueError(
                    f"cannot pack the grains into the box: solid fraction "
                    f"{grain_area / container.free_area:.3f} is above what the packing reaches; "
                    "lower n_grains or the grain size, or enlarge the box"
                )
            n_thicken, stalled = n_thicken + 1, 0
    phi = grain_area / container.free_area
    info = {
        "method": "inflate-and-relax (exact polygon overlaps, shapely)",
        "iterations": it,
        "gap": float(gap),
        "grain_area": grain_area,
        "free_area": float(container.free_area),
        "requested_free_area": float(requested_area),
        "thickenings": n_thicken,
    }
    return Packing(relaxer.pos.copy(), relaxer.ang.copy(), float(phi), n_thicken == 0, info)
