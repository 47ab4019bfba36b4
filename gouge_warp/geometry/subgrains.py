"""Split a grain outline into Voronoi subgrains and find the bonds between them.

Method (per grain):
1. Seeds on a hexagonal lattice (random orientation and offset), each moved by a random vector
   of length up to lattice_noise * subgrain_size; only seeds inside the outline are kept.
   The lattice spacing is chosen so that a lattice cell has the area of a disc of diameter
   subgrain_size (spacing = 0.952 * subgrain_size): subgrain_size is the mean subgrain
   diameter in the equal-area sense.
2. shapely's Voronoi diagram of the seeds, each cell intersected with the outline (GEOS does all
   clipping). A cell cut into several parts by a concave stretch of the outline gives one piece
   per part.
3. Vertices are made shared: every piece vertex within the merge tolerance of an outline vertex
   becomes that vertex; points on the outline are merged along the outline; interior points
   are merged with each other. After this step two neighbouring pieces refer to the *same*
   vertex records along their common boundary (the contact code bonds vertices lying on the
   neighbour's edge), and no polygon has two vertices closer than the tolerance.
4. Pieces below sliver_fraction of the mean subgrain area (pi subgrain_size^2 / 4) are merged
   into the neighbour with which they share the longest boundary; the merge is done on the
   shared vertex records, so the union is exact. The merged cell may be non-convex.
5. Vertices left collinear and used by one piece only (outline crossings of a removed
   boundary) are dropped. Bonds are the pairs of pieces sharing at least one edge, with the
   total shared length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

__all__ = [
    "LATTICE_SPACING_FACTOR",
    "SubgrainSplit",
    "hex_lattice_seeds",
    "shared_edge_bonds",
    "split_grain",
]

# Hexagonal cell area sqrt(3)/2 s^2 equals pi d^2 / 4 for s = d * sqrt(pi / (2 sqrt 3)).
LATTICE_SPACING_FACTOR = math.sqrt(math.pi / (2.0 * math.sqrt(3.0)))

# A point closer than this (times subgrain_size) to the outline is taken to lie on it: the
# crossings GEOS computes are on the outline to round-off.
_ON_OUTLINE = 1e-9
# Collinearity test for removable vertices: |sin| of the turning angle.
_COLLINEAR = 1e-9


@dataclass
class SubgrainSplit:
    """Subgrains of one grain.

    polygons: CCW (k, 2) vertex arrays, in the outline's frame (m).
    bonds: (n_bonds, 2) int32 pairs of local subgrain indices, i < j, sorted.
    bond_length: total shared edge length of each bonded pair (m).
    stats: counts of what the clean-up did (multi-part cells, slivers merged, ...).
    """

    polygons: list[np.ndarray]
    bonds: np.ndarray
    bond_length: np.ndarray
    stats: dict = field(default_factory=dict)


def hex_lattice_seeds(
    outline: np.ndarray, subgrain_size: float, lattice_noise: float, rng: np.random.Generator
) -> np.ndarray:
    """Seeds inside outline: a randomly oriented and offset hexagonal lattice, jittered.

    Each lattice point moves by a vector uniform in a disc of radius
    lattice_noise * subgrain_size. Returns (n, 2) seeds inside the outline (at least one).
    """
    spacing = LATTICE_SPACING_FACTOR * subgrain_size
    centre = outline.mean(axis=0)
    radius = float(np.hypot(*(outline - centre).T).max()) + spacing
    angle, off_u, off_v = rng.uniform(0.0, 1.0, size=3) * np.array([np.pi / 3.0, 1.0, 1.0])
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    a1 = rot @ np.array([spacing, 0.0])
    a2 = rot @ np.array([0.5 * spacing, 0.5 * math.sqrt(3.0) * spacing])
    n = int(math.ceil(radius / (0.5 * math.sqrt(3.0) * spacing))) + 1
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    i = i.ravel() + off_u
    j = j.ravel() + off_v
    pts = centre + i[:, None] * a1 + j[:, None] * a2
    jitter_r = lattice_noise * subgrain_size * np.sqrt(rng.uniform(0.0, 1.0, size=len(pts)))
    jitter_t = rng.uniform(0.0, 2.0 * np.pi, size=len(pts))
    pts = pts + np.column_stack([jitter_r * np.cos(jitter_t), jitter_r * np.sin(jitter_t)])
    inside = shapely.contains_xy(shapely.Polygon(outline), pts[:, 0], pts[:, 1])
    seeds = pts[inside]
    if len(seeds) == 0:
        rp = shapely.Polygon(outline).representative_point()
        seeds = np.array([[rp.x, rp.y]])
    return seeds


def _signed_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


def _ring_area(verts: np.ndarray, ring: list[int]) -> float:
    return _signed_area(verts[ring])


def _voronoi_pieces(outline: np.ndarray, seeds: np.ndarray) -> tuple[list[np.ndarray], int]:
    """CCW vertex arrays of the Voronoi cells clipped by the outline; count of multi-part cells."""
    grain = shapely.Polygon(outline)
    if len(seeds) < 2:
        return [outline.copy()], 0
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    pad = float((hi - lo).max())
    frame = shapely.box(lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad)
    cells = shapely.get_parts(
        shapely.voronoi_polygons(shapely.multipoints(seeds), extend_to=frame, ordered=True)
    )
    clipped = shapely.intersection(cells, grain)
    parts, owner = shapely.get_parts(clipped, return_index=True)
    while np.isin(shapely.get_type_id(parts), (4, 5, 6, 7)).any():  # nested collections
        parts, sub = shapely.get_parts(parts, return_index=True)
        owner = owner[sub]
    keep = (shapely.get_type_id(parts) == 3) & (shapely.area(parts) > 0)
    parts, owner = parts[keep], owner[keep]
    if (shapely.get_num_interior_rings(parts) > 0).any():
        raise RuntimeError("a clipped Voronoi cell has a hole (invalid grain outline?)")
    n_multi = int((np.bincount(owner) > 1).sum())
    coords, ring_of = shapely.get_coordinates(shapely.get_exterior_ring(parts), return_index=True)
    ends = np.cumsum(np.bincount(ring_of, minlength=len(parts)))
    pieces, start = [], 0
    for end in ends:
        xy = coords[start : end - 1]  # drop the closing vertex
        start = end
        pieces.append(np.ascontiguousarray(xy if _signed_area(xy) > 0 else xy[::-1]))
    return pieces, n_multi


def _snap(
    outline: np.ndarray, pieces: list[np.ndarray], tol: float, on_tol: float
) -> tuple[np.ndarray, list[list[int]], int]:
    """Shared vertex table and piece rings as index lists.

    Priority: outline vertices, then points on the outline (merged along it, so they stay on
    it), then interior points (merged among themselves). The outline therefore never moves and
    the pieces keep tiling it exactly.
    """
    k = len(outline)
    allv = np.concatenate(pieces)
    m = len(allv)
    rep = np.full(m, -1, dtype=np.int64)
    d_o, i_o = cKDTree(outline).query(allv)
    near_o = d_o <= tol
    rep[near_o] = i_o[near_o]
    table = [outline]
    n_table = k

    rest = np.nonzero(~near_o)[0]
    ring = shapely.LineString(np.vstack([outline, outline[:1]]))
    pts = shapely.points(allv[rest])
    on_b = shapely.distance(ring, pts) <= on_tol
    b_idx = rest[on_b]
    b_reps_xy = np.empty((0, 2))
    b_reps_id = np.empty(0, dtype=np.int64)
    if b_idx.size:
        s = shapely.line_locate_point(ring, pts[on_b])
        order = np.lexsort((b_idx, s))
        s_sorted, b_sorted = s[order], b_idx[order]
        new_cluster = np.concatenate([[True], np.diff(s_sorted) > tol])
        cluster = np.cumsum(new_cluster) - 1
        first = b_sorted[new_cluster]
        b_reps_xy = allv[first]
        b_reps_id = n_table + np.arange(len(first))
        rep[b_sorted] = b_reps_id[cluster]
        table.append(b_reps_xy)
        n_table += len(first)

    i_idx = rest[~on_b]
    if i_idx.size:
        pts_i = allv[i_idx]
        if len(b_reps_xy):
            d_b, j_b = cKDTree(b_reps_xy).query(pts_i)
            to_b = d_b <= tol
            rep[i_idx[to_b]] = b_reps_id[j_b[to_b]]
            i_idx, pts_i = i_idx[~to_b], pts_i[~to_b]
        if i_idx.size:
            pairs = cKDTree(pts_i).query_pairs(tol, output_type="ndarray")
            n_i = len(i_idx)
            graph = coo_matrix(
                (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n_i, n_i)
            )
            n_comp, label = connected_components(graph, directed=False)
            # representative: the first (lowest-index) member of each component
            first_member = np.full(n_comp, n_i, dtype=np.int64)
            np.minimum.at(first_member, label, np.arange(n_i))
            rep[i_idx] = n_table + label
            table.append(pts_i[first_member])
            n_table += n_comp
    verts = np.concatenate(table)
    n_snapped = int(m - len(np.unique(rep)))
    rings, start = [], 0
    for p in pieces:
        rings.append(rep[start : start + len(p)].tolist())
        start += len(p)
    return verts, rings, n_snapped


def _clean_ring(ring: list[int]) -> list[list[int]]:
    """Drop repeated and back-and-forth vertices; split a ring pinched at a vertex."""
    r = [v for i, v in enumerate(ring) if v != ring[i - 1]] if len(ring) > 1 else list(ring)
    changed = True
    while changed and len(r) >= 3:
        changed = False
        n = len(r)
        for i in range(n):
            if r[i - 1] == r[(i + 1) % n]:
                # spike a-b-a: drop b and the second a
                drop = {i, (i + 1) % n}
                r = [v for j, v in enumerate(r) if j not in drop]
                changed = True
                break
        if not changed:
            seen = {}
            for i, v in enumerate(r):
                if v in seen:
                    j = seen[v]
                    return _clean_ring(r[j:i]) + _clean_ring(r[i:] + r[:j])
                seen[v] = i
    return [r] if len(r) >= 3 else []


def _fix_t_junctions(verts: np.ndarray, rings: list[list[int]], tol: float) -> int:
    """Insert into each edge the vertices of other rings lying on it (T-junctions)."""
    ring_id = np.concatenate([np.full(len(r), i) for i, r in enumerate(rings)])
    a = np.concatenate([np.asarray(r) for r in rings])
    b = np.concatenate([np.asarray(r[1:] + r[:1]) for r in rings])
    used = np.unique(a)
    pa, pb = verts[a], verts[b]
    ab = pb - pa
    length = np.hypot(ab[:, 0], ab[:, 1])
    cand = cKDTree(verts[used]).query_ball_point(0.5 * (pa + pb), 0.5 * length + tol)
    n_cand = np.fromiter((len(c) for c in cand), dtype=np.int64, count=len(cand))
    if n_cand.sum() == 0:
        return 0
    edge = np.repeat(np.arange(len(a)), n_cand)
    c = used[np.concatenate([np.asarray(x, dtype=np.int64) for x in cand])]
    rel = verts[c] - pa[edge]
    t = (rel * ab[edge]).sum(1) / length[edge] ** 2
    off = rel - t[:, None] * ab[edge]
    hit = (c != a[edge]) & (c != b[edge]) & (t > 0) & (t < 1) & (np.hypot(off[:, 0], off[:, 1]) <= tol)
    if not hit.any():
        return 0
    inserts = {}
    for e, tt, cc in zip(edge[hit], t[hit], c[hit]):
        if cc not in rings[ring_id[e]]:
            inserts.setdefault(int(e), []).append((float(tt), int(cc)))
    if not inserts:
        return 0
    first_edge = np.concatenate([[0], np.cumsum([len(r) for r in rings])])
    for ri, ring in enumerate(rings):
        out = []
        for k, v in enumerate(ring):
            out.append(v)
            out.extend(cc for _, cc in sorted(inserts.get(int(first_edge[ri] + k), [])))
        rings[ri] = out
    return sum(len(v) for v in inserts.values())


def _edge_owner(rings: dict[int, list[int]]) -> dict[tuple[int, int], int]:
    owner = {}
    for pid, ring in rings.items():
        n = len(ring)
        for e in range(n):
            owner[(ring[e], ring[(e + 1) % n])] = pid
    return owner


def _merge_rings(a: list[int], b: list[int]) -> list[int] | None:
    """Union of two CCW rings sharing a contiguous run of edges, or None if not simple."""
    ea = {(a[i], a[(i + 1) % len(a)]) for i in range(len(a))}
    eb = {(b[i], b[(i + 1) % len(b)]) for i in range(len(b))}
    shared = {(u, v) for (u, v) in ea if (v, u) in eb}
    if not shared:
        return None
    nxt = {}
    for u, v in ea | eb:
        if (u, v) in shared or (v, u) in shared:
            continue
        if u in nxt:
            return None  # pinch: the union touches itself at u
        nxt[u] = v
    if not nxt:
        return None
    start = min(nxt)
    out, u = [start], nxt[start]
    while u != start:
        if u not in nxt or len(out) > len(nxt):
            return None
        out.append(u)
        u = nxt[u]
    if len(out) != len(nxt):
        return None  # two boundary loops: the union would have a hole
    return out


def _merge_slivers(
    verts: np.ndarray, rings: list[list[int]], min_area: float
) -> tuple[list[list[int]], int, int]:
    """Merge every piece smaller than min_area into its longest-boundary neighbour."""
    alive = dict(enumerate(rings))
    area = {i: _ring_area(verts, r) for i, r in alive.items()}
    merged = 0
    while True:
        small = sorted((area[i], i) for i in alive if area[i] < min_area)
        if not small or len(alive) == 1:
            break
        owner = _edge_owner(alive)
        done = False
        for _, i in small:
            ring = alive[i]
            shared = {}
            for e in range(len(ring)):
                u, v = ring[e], ring[(e + 1) % len(ring)]
                j = owner.get((v, u))
                if j is not None and j != i:
                    shared[j] = shared.get(j, 0.0) + math.hypot(*(verts[v] - verts[u]))
            for _, j in sorted((-length, j) for j, length in shared.items()):
                union = _merge_rings(alive[j], ring)
                if union is not None:
                    alive[j] = union
                    area[j] += area[i]
                    del alive[i], area[i]
                    merged += 1
                    done = True
                    break
            if done:
                break
        if not done:
            break
    unresolved = sum(1 for i in alive if area[i] < min_area) if len(alive) > 1 else 0
    return [alive[i] for i in sorted(alive)], merged, unresolved


def _drop_lonely_collinear(verts: np.ndarray, rings: list[list[int]], n_outline: int) -> int:
    """Remove collinear vertices that only one ring uses (they serve no neighbour)."""
    count = {}
    for r in rings:
        for v in r:
            count[v] = count.get(v, 0) + 1
    removed = 0
    for ri, r in enumerate(rings):
        changed = True
        while changed and len(r) > 3:
            changed = False
            n = len(r)
            for i in range(n):
                v = r[i]
                if v < n_outline or count[v] != 1:
                    continue
                p, q = verts[r[i - 1]], verts[r[(i + 1) % n]]
                d1, d2 = verts[v] - p, q - verts[v]
                cross = d1[0] * d2[1] - d1[1] * d2[0]
                if abs(cross) <= _COLLINEAR * math.hypot(*d1) * math.hypot(*d2) and np.dot(d1, d2) > 0:
                    r = r[:i] + r[i + 1 :]
                    removed += 1
                    changed = True
                    break
        rings[ri] = r
    return removed


def shared_edge_bonds(
    rings: list[list[int]], verts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i < j) of rings sharing an edge (same two vertex records, opposite directions)
    and their total shared length (m)."""
    owner = _edge_owner(dict(enumerate(rings)))
    length = {}
    for (u, v), i in owner.items():
        j = owner.get((v, u))
        if j is not None and i < j:
            length[(i, j)] = length.get((i, j), 0.0) + math.hypot(*(verts[v] - verts[u]))
    keys = sorted(length)
    bonds = np.array(keys, dtype=np.int32).reshape(-1, 2)
    return bonds, np.array([length[k] for k in keys], dtype=np.float64)


def split_grain(
    outline: np.ndarray,
    subgrain_size: float,
    rng: np.random.Generator,
    *,
    lattice_noise: float = 0.3,
    sliver_fraction: float = 0.1,
    vertex_merge_fraction: float = 0.01,
    gap_ini: float = 0.0,
) -> SubgrainSplit:
    """Split a CCW grain outline (k, 2) into Voronoi subgrains with their bond topology.

    subgrain_size: mean subgrain diameter d, m (equal-area diameter of a lattice cell).
    lattice_noise: largest seed displacement from its lattice site, as a fraction of d.
    sliver_fraction: pieces smaller than this fraction of pi d^2 / 4 are merged into a
        neighbour.
    vertex_merge_fraction: vertices closer than this fraction of d are merged into one.
    gap_ini: initial-contact tolerance, m; the merge tolerance is never below it, so every
        boundary pair closer than gap_ini ends up sharing vertex records (and is bonded).
    """
    outline = np.asarray(outline, dtype=np.float64)
    tol = max(vertex_merge_fraction * subgrain_size, gap_ini)
    edges = np.hypot(*(np.concatenate([outline[1:], outline[:1]]) - outline).T)
    if edges.min() <= tol:
        raise ValueError(
            f"the grain outline has two consecutive vertices {edges.min():.3g} m apart, not more than the "
            f"vertex merge tolerance {tol:.3g} m: resample it (outline_spacing) or lower vertex_merge_fraction"
        )
    if _signed_area(outline) <= 0 or not shapely.Polygon(outline).is_valid:
        raise ValueError("the grain outline must be a valid counter-clockwise simple polygon")
    seeds = hex_lattice_seeds(outline, subgrain_size, lattice_noise, rng)
    pieces, n_multi = _voronoi_pieces(outline, seeds)
    verts, raw_rings, n_snapped = _snap(outline, pieces, tol, _ON_OUTLINE * subgrain_size)
    rings = []
    for r in raw_rings:
        for loop in _clean_ring(r):
            a = _ring_area(verts, loop)
            if a > 0.0:
                rings.append(loop)
            elif a < -1e-9 * subgrain_size**2:
                raise RuntimeError("vertex merging turned a subgrain inside out")
    n_tjunction = _fix_t_junctions(verts, rings, _ON_OUTLINE * subgrain_size)
    min_area = sliver_fraction * math.pi * subgrain_size**2 / 4.0
    rings, n_merged, n_unresolved = _merge_slivers(verts, rings, min_area)
    n_collinear = _drop_lonely_collinear(verts, rings, len(outline))
    bonds, bond_length = shared_edge_bonds(rings, verts)
    polygons = [np.ascontiguousarray(verts[r]) for r in rings]
    stats = {
        "n_seeds": int(len(seeds)),
        "n_pieces": int(len(pieces)),
        "n_multipart_cells": int(n_multi),
        "n_vertices_merged": n_snapped,
        "n_t_junctions_fixed": n_tjunction,
        "n_slivers_merged": n_merged,
        "n_slivers_unresolved": n_unresolved,
        "n_collinear_removed": n_collinear,
    }
    return SubgrainSplit(polygons, bonds, bond_length, stats)
