"""Dense, non-overlapping packings of polygonal grains.

Method: hard-polygon Monte-Carlo compression (documented in docs/geometry.md).
1. The grains (fixed shapes and sizes, from the target size distribution) are dropped by
   random sequential addition into an enlarged container (solid fraction ~0.3), largest first.
2. The container is compressed towards its target size. Each sweep tries
   - a container move: every grain centre follows the container (an affine map), accepted if
     nothing overlaps; failing that, a move of the walls alone;
   - one random translation + rotation per grain, accepted if the grain stays clear of every
     other grain and wall by at least `gap` (in a layer, upward moves are accepted with
     probability exp(-dy / bias_length), a mild gravity that carries the free space to the
     top block).
   Step sizes adapt to keep moves accepted. The run ends when the container reaches its target,
   or when it stalls (then a box packing fails and a layer keeps its reached thickness).
Overlap tests are exact polygon tests (shapely dwithin), with a bounding-circle pre-filter and
minimum-image copies across a periodic seam.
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

    size_spread: standard deviation of ln(D) (0: all equal).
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
    """A rectangular box [x0, x1] x [y0, y1] with rigid walls (or periodic in x).

    Level 1 is the target box; level L > 1 is the box scaled by L about its centre (periodic:
    only the height, about y0).
    """

    x0: float
    x1: float
    y0: float
    y1: float
    periodic_x: bool = False

    biased = False

    @property
    def period(self) -> float | None:
        return self.x1 - self.x0 if self.periodic_x else None

    def bounds(self, level: float) -> tuple[float, float, float, float]:
        cx, cy = 0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1)
        hx, hy = 0.5 * (self.x1 - self.x0), 0.5 * (self.y1 - self.y0)
        if self.periodic_x:
            return self.x0, self.x1, self.y0, self.y0 + level * (self.y1 - self.y0)
        return cx - level * hx, cx + level * hx, cy - level * hy, cy + level * hy

    def target_level(self) -> float:
        return 1.0

    def free_area(self, level: float) -> float:
        bx0, bx1, by0, by1 = self.bounds(level)
        return (bx1 - bx0) * (by1 - by0)

    def level_for_area(self, area: float) -> float:
        a1 = self.free_area(1.0)
        return area / a1 if self.periodic_x else math.sqrt(area / a1)

    def walls_clear(self, verts: np.ndarray, poly, level: float, gap: float) -> bool:
        bx0, bx1, by0, by1 = self.bounds(level)
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        if lo[1] < by0 + gap or hi[1] > by1 - gap:
            return False
        return self.periodic_x or (lo[0] >= bx0 + gap and hi[0] <= bx1 - gap)

    def map_positions(self, pos: np.ndarray, old: float, new: float) -> np.ndarray:
        out = pos.copy()
        if self.periodic_x:
            out[:, 1] = self.y0 + (pos[:, 1] - self.y0) * (new / old)
        else:
            c = np.array([0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1)])
            out = c + (pos - c) * (new / old)
        return out

    def random_position(self, rng: np.random.Generator, level: float, margin: float) -> np.ndarray:
        bx0, bx1, by0, by1 = self.bounds(level)
        if self.periodic_x:
            return np.array([rng.uniform(bx0, bx1), rng.uniform(by0 + margin, by1 - margin)])
        return np.array([rng.uniform(bx0 + margin, bx1 - margin), rng.uniform(by0 + margin, by1 - margin)])


@dataclass
class LayerContainer:
    """A periodic-in-x layer between a fixed toothed bottom block (base line at y0) and a
    toothed top block whose base line is at y = level (the compressible dimension)."""

    x0: float
    period_length: float
    y0: float
    target_thickness: float  # mean free thickness (free area / period_length) at the target
    profile: ToothProfile
    block_thickness: float
    bottom_tooth_centre: float
    top_tooth_centre: float
    periodic_x = True
    biased = True
    _bottom: object = field(default=None, repr=False)
    _top_cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self._bottom = self._block(self.y0, "up", self.bottom_tooth_centre)

    @property
    def period(self) -> float:
        return self.period_length

    @property
    def teeth_area(self) -> float:
        """Area of the teeth of both blocks within one period, m^2."""
        return 2 * self.profile.teeth_per_period(self.period_length) * self.profile.tooth_area

    def _block(self, base_y: float, facing: str, centre: float):
        poly = shapely.Polygon(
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
        shapely.prepare(poly)
        return poly

    def top_block(self, level: float):
        if level not in self._top_cache:
            self._top_cache.clear()
            self._top_cache[level] = self._block(level, "down", self.top_tooth_centre)
        return self._top_cache[level]

    def target_level(self) -> float:
        return self.y0 + self.target_thickness + self.teeth_area / self.period_length

    def free_area(self, level: float) -> float:
        return self.period_length * (level - self.y0) - self.teeth_area

    def level_for_area(self, area: float) -> float:
        return self.y0 + (area + self.teeth_area) / self.period_length

    def walls_clear(self, verts: np.ndarray, poly, level: float, gap: float) -> bool:
        lo, hi = verts[:, 1].min(), verts[:, 1].max()
        h = self.profile.tooth_height
        if lo < self.y0 + gap or hi > level - gap:
            return False
        if lo < self.y0 + h + gap and shapely.dwithin(self._bottom, poly, gap):
            return False
        if hi > level - h - gap and shapely.dwithin(self.top_block(level), poly, gap):
            return False
        return True

    def map_positions(self, pos: np.ndarray, old: float, new: float) -> np.ndarray:
        # grains above the bottom tooth crests follow the top block proportionally
        ref = self.y0 + self.profile.tooth_height
        out = pos.copy()
        above = pos[:, 1] > ref
        out[above, 1] = ref + (pos[above, 1] - ref) * ((new - ref) / (old - ref))
        return out

    def random_position(self, rng: np.random.Generator, level: float, margin: float) -> np.ndarray:
        return np.array(
            [rng.uniform(self.x0, self.x0 + self.period_length), rng.uniform(self.y0 + margin, level - margin)]
        )


@dataclass
class Packing:
    """Result of pack_grains.

    positions: (N, 2) world position of each grain's body origin (its centroid), m; in a
        periodic container x is wrapped into [x0, x0 + period).
    angles: (N,) rotation of each grain from its body frame, rad.
    level: final container level (box: scale, 1 = target; layer: y of the top block base, m).
    solid_fraction: grain area / free container area at the final level.
    reached_target: whether the container reached its target level.
    """

    positions: np.ndarray
    angles: np.ndarray
    level: float
    solid_fraction: float
    reached_target: bool
    info: dict

    def outlines(self, bodies: list[np.ndarray]) -> list[np.ndarray]:
        return [_place(b, p, a) for b, p, a in zip(bodies, self.positions, self.angles)]


def _rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _place(body: np.ndarray, pos: np.ndarray, ang: float) -> np.ndarray:
    return body @ _rot(ang).T + pos


class _HardPolygonMC:
    def __init__(self, bodies, container, rng, gap, bias_length):
        self.bodies = [np.asarray(b, dtype=np.float64) for b in bodies]
        self.n = len(bodies)
        self.radius = np.array([np.hypot(*b.T).max() for b in self.bodies])
        self.size = np.array([math.sqrt(4 * polygon_area(b) / math.pi) for b in self.bodies])
        self.container = container
        self.rng = rng
        self.gap = gap
        self.bias_length = bias_length
        self.period = container.period
        self.pos = np.zeros((self.n, 2))
        self.ang = np.zeros(self.n)
        self.placed = np.zeros(self.n, dtype=bool)
        self.verts = [None] * self.n
        self.polys = np.empty(self.n, dtype=object)

    # --- geometry -------------------------------------------------------------------------
    def _offsets(self, p: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Image offsets (added to the other grains) giving the minimum image."""
        off = np.zeros((len(idx), 2))
        if self.period is not None:
            dx = self.pos[idx, 0] - p[0]
            off[:, 0] = -self.period * np.round(dx / self.period)
        return off

    def _clear_of_grains(self, i: int, p: np.ndarray, verts: np.ndarray, poly) -> bool:
        others = np.nonzero(self.placed)[0]
        others = others[others != i]
        if not len(others):
            return True
        off = self._offsets(p, others)
        d = np.hypot(*(self.pos[others] + off - p).T)
        near = d < self.radius[others] + self.radius[i] + self.gap
        if not near.any():
            return True
        idx, off = others[near], off[near]
        for shift in np.unique(off[:, 0]):
            sel = idx[off[:, 0] == shift]
            test = poly if shift == 0 else shapely.polygons(verts - [shift, 0.0])
            if shapely.dwithin(test, self.polys[sel], self.gap).any():
                return False
        return True

    def _wrap(self, p: np.ndarray) -> np.ndarray:
        if self.period is not None:
            x0 = self.container.x0
            p = p.copy()
            p[0] = x0 + (p[0] - x0) % self.period
        return p

    def _try(self, i: int, p: np.ndarray, a: float, level: float) -> bool:
        p = self._wrap(p)
        verts = _place(self.bodies[i], p, a)
        poly = shapely.polygons(verts)
        if not self.container.walls_clear(verts, poly, level, self.gap):
            return False
        if not self._clear_of_grains(i, p, verts, poly):
            return False
        self.pos[i], self.ang[i], self.verts[i], self.polys[i] = p, a, verts, poly
        self.placed[i] = True
        return True

    def _all_clear(self, pos: np.ndarray, level: float) -> bool:
        """Whether all grains at pos (same angles) are clear of each other and the walls."""
        verts = [_place(b, p, a) for b, p, a in zip(self.bodies, pos, self.ang)]
        polys = np.array([shapely.polygons(v) for v in verts], dtype=object)
        for v, poly in zip(verts, polys):
            if not self.container.walls_clear(v, poly, level, self.gap):
                return False
        diff = pos[:, None, :] - pos[None, :, :]
        if self.period is not None:
            diff[..., 0] -= self.period * np.round(diff[..., 0] / self.period)
        dist = np.hypot(diff[..., 0], diff[..., 1])
        reach = self.radius[:, None] + self.radius[None, :] + self.gap
        ii, jj = np.nonzero(np.triu(dist < reach, 1))
        if len(ii):
            shift = (pos[ii, 0] - pos[jj, 0]) - diff[ii, jj, 0]  # image offset of j
            moved = np.array(
                [polys[j] if s == 0 else shapely.polygons(verts[j] + [s, 0.0]) for j, s in zip(jj, shift)]
            )
            if shapely.dwithin(polys[ii], moved, self.gap).any():
                return False
        self.pos, self.verts, self.polys = pos, verts, polys
        return True

    def _walls_only_clear(self, level: float) -> bool:
        return all(
            self.container.walls_clear(v, poly, level, self.gap) for v, poly in zip(self.verts, self.polys)
        )

    # --- stages ---------------------------------------------------------------------------
    def place_all(self, level: float, max_tries: int = 400) -> float:
        """Random sequential addition, largest grains first; enlarges the container on failure."""
        order = np.argsort(-self.size, kind="stable")
        for i in order:
            while True:
                for _ in range(max_tries):
                    margin = self.radius[i]
                    p = self.container.random_position(self.rng, level, min(margin, 0.45 * self._extent(level)))
                    if self._try(i, p, self.rng.uniform(0.0, 2.0 * math.pi), level):
                        break
                else:
                    level = self._grow(level)
                    continue
                break
        return level

    def _extent(self, level: float) -> float:
        c = self.container
        if isinstance(c, BoxContainer):
            bx0, bx1, by0, by1 = c.bounds(level)
            return by1 - by0
        return level - c.y0

    def _grow(self, level: float) -> float:
        target = self.container.target_level()
        if isinstance(self.container, BoxContainer):
            return level * 1.1
        return level + 0.1 * (level - self.container.y0 if level > target else target - self.container.y0)

    def compress(self, level: float, max_sweeps: int, stall_sweeps: int) -> tuple[float, int, bool]:
        target = self.container.target_level()
        span = abs(level - target) if level != target else 1.0
        step = 0.05 * span
        min_step = 1e-6 * span
        move = 0.1 * self.size.copy()
        best, since_best = level, 0
        sweeps = 0
        while level > target and sweeps < max_sweeps:
            sweeps += 1
            new = max(target, level - step)
            if self._all_clear(self.container.map_positions(self.pos, level, new), new):
                level, step = new, min(step * 1.5, 0.2 * span)
            elif self._walls_only_clear(new):
                level, step = new, min(step * 1.2, 0.2 * span)
            else:
                step = max(step * 0.5, min_step)
            self._sweep(level, move)
            if level < best - 1e-4 * span:
                best, since_best = level, 0
            else:
                since_best += 1
                if since_best >= stall_sweeps:
                    break
        return level, sweeps, level <= target

    def _sweep(self, level: float, move: np.ndarray) -> None:
        for i in self.rng.permutation(self.n):
            step = move[i]
            dp = self.rng.uniform(-step, step, size=2)
            da = self.rng.uniform(-1.0, 1.0) * step / self.radius[i]
            u = self.rng.uniform()
            if self.container.biased and dp[1] > 0 and u > math.exp(-dp[1] / self.bias_length):
                continue
            if self._try(i, self.pos[i] + dp, self.ang[i] + da, level):
                move[i] = min(move[i] * 1.1, 0.3 * self.size[i])
            else:
                move[i] = max(move[i] * 0.9, 1e-4 * self.size[i])


def pack_grains(
    bodies: list[np.ndarray],
    container: BoxContainer | LayerContainer,
    rng: np.random.Generator,
    *,
    gap: float,
    start_fraction: float = 0.3,
    max_sweeps: int = 3000,
    stall_sweeps: int = 300,
    bias_length: float | None = None,
) -> Packing:
    """Pack grains (body-frame CCW outlines, centroid at the origin) into a container.

    gap: smallest clearance kept between grains and between grains and walls, m.
    start_fraction: solid fraction of the loose random placement the compression starts from.
    max_sweeps / stall_sweeps: stop after this many sweeps, or after this many sweeps without
        progress of the container.
    bias_length: length scale of the downward bias of the layer container (default 2 % of the
        mean grain size).
    """
    if not bodies:
        raise ValueError("n_grains must be >= 1")
    grain_area = float(sum(polygon_area(b) for b in bodies))
    mc = _HardPolygonMC(
        bodies, container, rng, gap,
        bias_length if bias_length is not None else 0.02 * float(np.mean([math.sqrt(4 * polygon_area(b) / math.pi) for b in bodies])),
    )
    target = container.target_level()
    start = max(target, container.level_for_area(grain_area / start_fraction))
    level = mc.place_all(start)
    level, sweeps, reached = mc.compress(level, max_sweeps, stall_sweeps)
    phi = grain_area / container.free_area(level)
    info = {
        "method": "hard-polygon Monte-Carlo compression",
        "start_level": float(start),
        "sweeps": int(sweeps),
        "gap": float(gap),
        "grain_area": grain_area,
        "free_area": float(container.free_area(level)),
    }
    return Packing(mc.pos.copy(), mc.ang.copy(), float(level), float(phi), bool(reached), info)
