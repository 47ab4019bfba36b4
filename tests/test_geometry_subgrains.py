"""Subgrain tessellation of one grain: tiling, validity, bonds, shared vertices."""

import math

import numpy as np

from gouge_warp.geometry import figures
import pytest
import shapely

from gouge_warp.geometry.fourier import FourierDescriptors, grain_outline, polygon_area
from gouge_warp.geometry.sample import Sample
from gouge_warp.geometry.subgrains import LATTICE_SPACING_FACTOR, split_grain
from gouge_warp.geometry.validate import check_sample, shared_edges_from_coordinates

D_SUB = 10e-6


def comb_outline(d=D_SUB):
    """A disc with seven narrow slots: Voronoi cells straddling a slot come out in two parts."""
    return figures.comb_outline(d)

def grains():
    """(outline, split) for a few default grains, a rough grain and the comb."""
    out = []
    rng = np.random.default_rng(11)
    rough = FourierDescriptors(d2=0.2, d3=0.15, d8=0.03, beta=-0.5, gamma=-2.2)
    for k, desc in enumerate([FourierDescriptors()] * 3 + [rough] * 3):
        xy = grain_outline(desc, rng, diameter=120e-6, spacing=D_SUB / 3)
        out.append((xy, split_grain(xy, D_SUB, np.random.default_rng(k), lattice_noise=0.4)))
    xy = comb_outline()
    out.append((xy, split_grain(xy, D_SUB, np.random.default_rng(99), lattice_noise=0.4)))
    return out


GRAINS = grains()


def as_sample(xy, split, sliver_fraction=0.1):
    return Sample(
        polygons=split.polygons,
        grain_id=np.zeros(len(split.polygons), dtype=np.int32),
        bonds=split.bonds,
        bond_length=split.bond_length,
        grain_outlines=[xy],
        domain=dict(x0=-1.0, x1=1.0, y0=-1.0, y1=1.0, periodic_x=False),
        info={"parameters": {"subgrain_size": D_SUB, "sliver_fraction": sliver_fraction}},
    )


@pytest.mark.parametrize("k", range(len(GRAINS)))
def test_subgrains_tile_the_grain(k):
    xy, split = GRAINS[k]
    a = polygon_area(xy)
    assert sum(polygon_area(p) for p in split.polygons) == pytest.approx(a, rel=1e-12)
    union = shapely.union_all([shapely.Polygon(p) for p in split.polygons])
    assert shapely.symmetric_difference(union, shapely.Polygon(xy)).area < 1e-12 * a


@pytest.mark.parametrize("k", range(len(GRAINS)))
def test_no_two_subgrains_overlap(k):
    _, split = GRAINS[k]
    polys = np.array([shapely.Polygon(p) for p in split.polygons])
    tree = shapely.STRtree(polys)
    ii, jj = tree.query(polys, predicate="intersects")
    keep = ii < jj
    overlap = shapely.area(shapely.intersection(polys[ii[keep]], polys[jj[keep]]))
    assert overlap.max() < 1e-12 * D_SUB**2


@pytest.mark.parametrize("k", range(len(GRAINS)))
def test_every_subgrain_valid_ccw_above_sliver_limit(k):
    _, split = GRAINS[k]
    min_area = 0.1 * math.pi * D_SUB**2 / 4
    for p in split.polygons:
        assert p.dtype == np.float64 and p.shape[1] == 2 and len(p) >= 3
        assert shapely.Polygon(p).is_valid
        assert polygon_area(p) > min_area
        edges = np.hypot(*(np.roll(p, -1, axis=0) - p).T)
        assert edges.min() >= 0.01 * D_SUB * (1 - 1e-9)  # merge tolerance: no near-duplicates
    assert split.stats["n_slivers_unresolved"] == 0


@pytest.mark.parametrize("k", range(len(GRAINS)))
def test_bonds_are_the_shared_edges(k):
    xy, split = GRAINS[k]
    bonds = split.bonds
    assert bonds.dtype == np.int32 and (bonds[:, 0] < bonds[:, 1]).all()
    assert len(np.unique(bonds, axis=0)) == len(bonds)
    shared = shared_edges_from_coordinates(split.polygons, 1e-9 * D_SUB)
    assert set(shared) == {tuple(b) for b in bonds.tolist()}
    for (i, j), length in zip(bonds.tolist(), split.bond_length):
        assert length == pytest.approx(shared[(i, j)], rel=1e-12)
        common = shapely.intersection(shapely.Polygon(split.polygons[i]).boundary,
                                      shapely.Polygon(split.polygons[j]).boundary)
        assert common.length == pytest.approx(length, rel=1e-9)
    # symmetric: the neighbour relation seen from either side is the same
    nb = {}
    for i, j in bonds.tolist():
        nb.setdefault(i, set()).add(j)
        nb.setdefault(j, set()).add(i)
    assert all(i in nb[j] for i in nb for j in nb[i])


@pytest.mark.parametrize("k", range(len(GRAINS)))
def test_bonded_lengths_sum_to_the_internal_boundary(k):
    xy, split = GRAINS[k]
    perimeters = sum(shapely.Polygon(p).length for p in split.polygons)
    internal = 0.5 * (perimeters - shapely.Polygon(xy).length)
    assert split.bond_length.sum() == pytest.approx(internal, rel=1e-12)


@pytest.mark.parametrize("k", range(len(GRAINS)))
def test_shared_edges_have_coincident_vertices(k):
    xy, split = GRAINS[k]
    check_sample(as_sample(xy, split))  # includes: no vertex lies inside a neighbour's edge
    # and the shared vertices are bitwise equal in both polygons
    for i, j in split.bonds.tolist():
        a = {tuple(v) for v in split.polygons[i]}
        b = {tuple(v) for v in split.polygons[j]}
        assert len(a & b) >= 2


def test_concave_outline_gives_multipart_cells_that_are_split_or_merged():
    xy, split = GRAINS[-1]
    assert split.stats["n_multipart_cells"] > 0
    assert split.stats["n_slivers_merged"] > 0
    for p in split.polygons:
        assert shapely.get_type_id(shapely.Polygon(p)) == 3  # single polygons only


def test_mean_subgrain_area_matches_the_subgrain_size():
    d = 5e-6
    disc = grain_outline(FourierDescriptors.disc(), np.random.default_rng(0), diameter=300e-6, spacing=d / 3)
    split = split_grain(disc, d, np.random.default_rng(0))
    mean_area = polygon_area(disc) / len(split.polygons)
    assert mean_area == pytest.approx(math.pi * d * d / 4, rel=0.04)
    assert LATTICE_SPACING_FACTOR == pytest.approx(0.9523, abs=1e-4)


def test_no_noise_gives_a_regular_hexagonal_interior():
    disc = grain_outline(FourierDescriptors.disc(), np.random.default_rng(0), diameter=100e-6, spacing=D_SUB / 3)
    split = split_grain(disc, D_SUB, np.random.default_rng(0), lattice_noise=0.0)
    interior = [p for p in split.polygons if np.hypot(*p.T).max() < 40e-6]
    assert interior and all(len(p) == 6 for p in interior)
    areas = [polygon_area(p) for p in interior]
    assert np.ptp(areas) < 1e-9 * np.mean(areas)


def test_gap_ini_sets_a_floor_on_the_merge_tolerance():
    xy, _ = GRAINS[0]
    split = split_grain(xy, D_SUB, np.random.default_rng(0), vertex_merge_fraction=1e-4, gap_ini=0.02 * D_SUB)
    edges = min(np.hypot(*(np.roll(p, -1, axis=0) - p).T).min() for p in split.polygons)
    assert edges >= 0.02 * D_SUB * (1 - 1e-9)


def test_outline_with_near_duplicate_vertices_is_refused():
    xy, _ = GRAINS[0]
    bad = np.insert(xy, 1, xy[0] + 1e-4 * D_SUB, axis=0)
    with pytest.raises(ValueError, match="outline"):
        split_grain(bad, D_SUB, np.random.default_rng(0))


def test_grain_smaller_than_a_subgrain_is_one_subgrain():
    disc = grain_outline(FourierDescriptors.disc(), np.random.default_rng(0), diameter=0.5 * D_SUB, spacing=D_SUB / 10)
    split = split_grain(disc, D_SUB, np.random.default_rng(0))
    assert len(split.polygons) == 1 and len(split.bonds) == 0
    assert np.array_equal(split.polygons[0], disc)


def test_split_is_deterministic():
    xy, split = GRAINS[0]
    again = split_grain(xy, D_SUB, np.random.default_rng(0), lattice_noise=0.4)
    assert len(again.polygons) == len(split.polygons)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(again.polygons, split.polygons))
    assert again.bonds.tobytes() == split.bonds.tobytes()
    other = split_grain(xy, D_SUB, np.random.default_rng(1), lattice_noise=0.4)
    assert len(other.polygons) != len(split.polygons) or any(
        a.shape != b.shape or not np.array_equal(a, b) for a, b in zip(other.polygons, split.polygons)
    )
