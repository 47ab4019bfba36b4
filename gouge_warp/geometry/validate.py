"""Independent checks of a Sample (used by the tests; cheap enough to run before a simulation).

check_sample(sample) raises SampleError naming the first broken property and returns a dict of
measured quantities (worst area error, smallest edge, ...). It re-derives everything from the
polygons themselves (shapely, KD-trees), not from the generator's internal tables.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .fourier import polygon_area, polygon_centroid
from .sample import Sample

__all__ = ["SampleError", "check_packing", "check_sample", "shared_edges_from_coordinates", "unwrapped_grain"]


class SampleError(AssertionError):
    """A sample breaks one of the properties the simulation relies on."""


def unwrapped_grain(sample: Sample, g: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """Subgrain indices and polygons of grain g, shifted to the image nearest its outline."""
    idx = np.nonzero(sample.grain_id == g)[0]
    polys = [sample.polygons[i] for i in idx]
    if sample.domain.get("periodic_x"):
        period = sample.domain["x1"] - sample.domain["x0"]
        cx = polygon_centroid(sample.grain_outlines[g])[0]
        out = []
        for p in polys:
            shift = period * round((cx - polygon_centroid(p)[0]) / period)
            out.append(p + [shift, 0.0] if shift else p)
        polys = out
    return idx, polys


def _cluster(points: np.ndarray, tol: float) -> np.ndarray:
    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    n = len(points)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def shared_edges_from_coordinates(polys: list[np.ndarray], tol: float) -> dict[tuple[int, int], float]:
    """{(i, j): shared length} for polygons (i < j) having an edge whose two end points coincide
    (within tol) with the end points of an edge of the other, in opposite direction."""
    pts = np.concatenate(polys)
    label = _cluster(pts, tol)
    owner, start = {}, 0
    for i, p in enumerate(polys):
        ids = label[start : start + len(p)]
        start += len(p)
        for e in range(len(p)):
            owner[(int(ids[e]), int(ids[(e + 1) % len(p)]))] = (i, e)
    shared = {}
    for (u, v), (i, e) in owner.items():
        other = owner.get((v, u))
        if other is not None and i < other[0]:
            p = polys[i]
            length = math.hypot(*(p[(e + 1) % len(p)] - p[e]))
            shared[(i, other[0])] = shared.get((i, other[0]), 0.0) + length
    return shared


def _t_junctions(polys: list[np.ndarray], tol: float) -> int:
    """Vertices lying within tol on the interior of another polygon's edge."""
    pts = np.concatenate(polys)
    owner = np.concatenate([np.full(len(p), i) for i, p in enumerate(polys)])
    nxt = np.concatenate([np.concatenate([p[1:], p[:1]]) for p in polys])
    ab = nxt - pts
    length = np.hypot(ab[:, 0], ab[:, 1])
    cand = cKDTree(pts).query_ball_point(0.5 * (pts + nxt), 0.5 * length + tol)
    n_cand = np.fromiter((len(c) for c in cand), dtype=np.int64, count=len(cand))
    edge = np.repeat(np.arange(len(pts)), n_cand)
    c = np.concatenate([np.asarray(x, dtype=np.int64) for x in cand])
    other = owner[c] != owner[edge]
    edge, c = edge[other], c[other]
    rel = pts[c] - pts[edge]
    t = (rel * ab[edge]).sum(1) / length[edge] ** 2
    off = np.hypot(*(rel - t[:, None] * ab[edge]).T)
    end = np.minimum(np.hypot(*rel.T), np.hypot(*(pts[c] - nxt[edge]).T))
    return int(((t > 0) & (t < 1) & (off <= tol) & (end > tol)).sum())


def check_sample(
    sample: Sample,
    *,
    subgrain_size: float | None = None,
    sliver_fraction: float | None = None,
    area_rtol: float = 1e-9,
    check_t_junctions: bool = True,
) -> dict:
    """Check the properties the contact code relies on; raise SampleError on the first failure.

    subgrain_size / sliver_fraction default to the sample's info["parameters"].
    """
    params = sample.info.get("parameters", {})
    d = subgrain_size or params.get("subgrain_size")
    sliver = params.get("sliver_fraction", 0.0) if sliver_fraction is None else sliver_fraction
    if d is None:
        raise ValueError("subgrain_size is needed (not in sample.info['parameters'])")
    n = sample.n_subgrains
    gid = np.asarray(sample.grain_id)
    if gid.dtype != np.int32 or gid.shape != (n,):
        raise SampleError("grain_id must be int32 with one entry per subgrain")
    if (np.diff(gid) < 0).any():
        raise SampleError("subgrains are not grouped by grain")
    min_area = sliver * math.pi * d * d / 4.0
    alone = np.bincount(gid)[gid] == 1  # a grain of one subgrain may be smaller than a sliver
    min_edge = np.inf
    for k, p in enumerate(sample.polygons):
        if p.dtype != np.float64 or p.ndim != 2 or p.shape[1] != 2 or len(p) < 3 or not np.isfinite(p).all():
            raise SampleError(f"subgrain {k}: not a finite (k >= 3, 2) float64 array")
        edges = np.hypot(*(np.concatenate([p[1:], p[:1]]) - p).T)
        min_edge = min(min_edge, float(edges.min()))
        if edges.min() <= 1e-3 * d:
            raise SampleError(f"subgrain {k}: two consecutive vertices closer than 1e-3 subgrain_size")
        a = polygon_area(p)
        if a <= 0:
            raise SampleError(f"subgrain {k}: not counter-clockwise")
        if a < min_area * (1 - 1e-9) and not alone[k]:
            raise SampleError(f"subgrain {k}: area {a:g} below the sliver limit {min_area:g}")
    polys = shapely.polygons([shapely.linearrings(p) for p in sample.polygons])
    bad = np.nonzero(~shapely.is_valid(polys))[0]
    if len(bad):
        raise SampleError(f"subgrain {bad[0]}: invalid polygon ({shapely.is_valid_reason(polys[bad[0]])})")

    bonds = np.asarray(sample.bonds)
    if bonds.dtype != np.int32 or bonds.ndim != 2 or bonds.shape[1] != 2:
        raise SampleError("bonds must be an (n, 2) int32 array")
    if len(bonds):
        if (bonds[:, 0] >= bonds[:, 1]).any():
            raise SampleError("a bond has i >= j")
        if len(np.unique(bonds, axis=0)) != len(bonds):
            raise SampleError("duplicate bonds")
        if (gid[bonds[:, 0]] != gid[bonds[:, 1]]).any():
            raise SampleError("a bond joins two grains")
        if not (sample.bond_length > 0).all():
            raise SampleError("a bond has no length")
    bond_map = {(int(i), int(j)): float(L) for (i, j), L in zip(bonds, sample.bond_length)}

    worst_area, worst_bond, n_tj = 0.0, 0.0, 0
    found = {}
    for g in range(sample.n_grains):
        idx, gpolys = unwrapped_grain(sample, g)
        outline = sample.grain_outlines[g]
        a_grain = polygon_area(outline)
        a_sum = sum(polygon_area(p) for p in gpolys)
        worst_area = max(worst_area, abs(a_sum - a_grain) / a_grain)
        sp = shapely.polygons([shapely.linearrings(p) for p in gpolys])
        union = shapely.union_all(sp)
        sym = shapely.symmetric_difference(union, shapely.Polygon(outline)).area / a_grain
        if abs(a_sum - a_grain) > area_rtol * a_grain or sym > area_rtol:
            raise SampleError(f"grain {g}: subgrains do not tile the outline (area error "
                              f"{abs(a_sum - a_grain) / a_grain:.2e}, symmetric difference {sym:.2e})")
        tree = shapely.STRtree(sp)
        ii, jj = tree.query(sp, predicate="overlaps")
        keep = ii < jj
        if keep.any():
            overlap = shapely.area(shapely.intersection(sp[ii[keep]], sp[jj[keep]]))
            if overlap.max() > area_rtol * math.pi * d * d / 4:
                raise SampleError(f"grain {g}: subgrains overlap (area {overlap.max():.2e} m^2)")
        shared = shared_edges_from_coordinates(gpolys, 1e-9 * d)
        for (a, b), length in shared.items():
            key = (int(idx[a]), int(idx[b]))
            found[key] = length
        # bonded edges seen by shapely: boundaries intersecting in a line
        if check_t_junctions:
            n_tj += _t_junctions(gpolys, 1e-9 * d)
    if n_tj:
        raise SampleError(f"{n_tj} vertices lie on a neighbour's edge without being its vertex")
    if set(found) != set(bond_map):
        missing = sorted(set(found) - set(bond_map))[:3]
        extra = sorted(set(bond_map) - set(found))[:3]
        raise SampleError(f"bonds do not match the shared edges (missing {missing}, extra {extra})")
    for key, length in found.items():
        worst_bond = max(worst_bond, abs(length - bond_map[key]) / length)
    if worst_bond > 1e-9:
        raise SampleError(f"bond lengths differ from the shared edge lengths (rel. {worst_bond:.2e})")
    return {
        "worst_area_error": worst_area,
        "worst_bond_length_error": worst_bond,
        "min_edge_length": min_edge,
        "n_subgrains": n,
        "n_bonds": len(bonds),
    }


def check_packing(sample: Sample, *, gap: float = 0.0) -> dict:
    """Grains do not overlap each other or the walls (periodic images included) and lie in the
    domain (x wrapped across a periodic seam). Returns the smallest clearance found (m)."""
    dom = sample.domain
    periodic = bool(dom.get("periodic_x"))
    period = dom["x1"] - dom["x0"]
    outlines = shapely.polygons([shapely.linearrings(o) for o in sample.grain_outlines])
    shifts = [-period, 0.0, period] if periodic else [0.0]
    copies = [shapely.polygons([shapely.linearrings(o + [s, 0.0]) for o in sample.grain_outlines]) for s in shifts]
    allg = np.concatenate(copies)
    owner = np.tile(np.arange(sample.n_grains), len(shifts))
    tree = shapely.STRtree(allg)
    if gap > 0:
        ii, jj = tree.query(outlines, predicate="dwithin", distance=gap)
    else:
        ii, jj = tree.query(outlines, predicate="intersects")
    clash = owner[jj] != ii
    if clash.any():
        dist = shapely.distance(outlines[ii[clash]], allg[jj[clash]])
        if (dist <= gap).any():
            k = int(np.argmin(dist))
            raise SampleError(f"grains {ii[clash][k]} and {owner[jj[clash]][k]} are {dist[k]:.3g} m apart")
    min_clear = np.inf
    for name, w in sample.walls.items():
        for s in shifts:
            dist = shapely.distance(shapely.Polygon(w + [s, 0.0]), outlines)
            if (dist <= gap).any():
                raise SampleError(f"grain {int(np.argmin(dist))} touches wall {name}")
            min_clear = min(min_clear, float(dist.min()))
    for g, o in enumerate(sample.grain_outlines):
        lo, hi = o.min(axis=0), o.max(axis=0)
        if lo[1] < dom["y0"] or hi[1] > dom["y1"]:
            raise SampleError(f"grain {g} leaves the domain in y")
        if periodic:
            cx = polygon_centroid(o)[0]
            if not dom["x0"] <= cx < dom["x1"]:
                raise SampleError(f"grain {g}: centroid not wrapped into [x0, x1)")
        elif lo[0] < dom["x0"] or hi[0] > dom["x1"]:
            raise SampleError(f"grain {g} leaves the domain in x")
    if periodic:
        cx = np.array([polygon_centroid(p)[0] for p in sample.polygons])
        if ((cx < dom["x0"]) | (cx >= dom["x1"])).any():
            raise SampleError("a subgrain centroid is not wrapped into [x0, x1)")
    return {"min_wall_clearance": min_clear}
