"""Grain sizes, toothed blocks and the inflate-and-relax packing."""

import math

import numpy as np
import pytest
import shapely

from gouge_warp.geometry.fourier import FourierDescriptors, grain_outline, polygon_area
from gouge_warp.geometry.packing import BoxContainer, LayerContainer, lognormal_diameters, pack_grains
from gouge_warp.geometry.teeth import ToothProfile, toothed_block


def area_weighted_median(d):
    order = np.sort(d)
    a = order**2
    mid = (np.cumsum(a) - 0.5 * a) / a.sum()
    return float(np.interp(0.5, mid, order))


def test_lognormal_diameters_honour_d50_and_spread():
    d = lognormal_diameters(400, 285e-6, 0.2, np.random.default_rng(0))
    assert area_weighted_median(d) == pytest.approx(285e-6, rel=1e-12)
    assert np.std(np.log(d)) == pytest.approx(0.2, rel=0.05)
    assert np.array_equal(lognormal_diameters(5, 1e-4, 0.0, np.random.default_rng(1)), np.full(5, 1e-4))
    with pytest.raises(ValueError, match="size_spread"):
        lognormal_diameters(5, 1e-4, -0.1, np.random.default_rng(1))


def test_toothed_blocks_are_ccw_periodic_one_period_polygons():
    prof = ToothProfile(tooth_height=1e-3, tooth_spacing=2e-3, tooth_base_width=1e-3, tooth_tip_width=0.2e-3)
    for facing, centre in (("up", 0.5e-3), ("down", 1.5e-3), ("up", 0.1e-3)):  # last: a tooth across the seam
        blk = toothed_block(prof, x0=0.0, period_length=2e-3, base_y=0.0, facing=facing,
                            block_thickness=0.5e-3, tooth_centre=centre)
        assert polygon_area(blk) > 0 and shapely.Polygon(blk).is_valid
        assert blk[:, 0].min() == 0.0 and blk[:, 0].max() == 2e-3
        assert polygon_area(blk) == pytest.approx(2e-3 * 0.5e-3 + prof.tooth_area, rel=1e-12)
        at_left, at_right = blk[blk[:, 0] == 0.0, 1], blk[blk[:, 0] == 2e-3, 1]
        if facing == "up":  # the face is the top side: same height on both sides of the seam
            assert at_left.max() == pytest.approx(at_right.max(), abs=1e-15)
        else:
            assert at_left.min() == pytest.approx(at_right.min(), abs=1e-15)
    assert prof.tooth_area == pytest.approx(0.6e-6)


def test_tooth_profile_validation():
    with pytest.raises(ValueError, match="tooth_tip_width"):
        ToothProfile(tooth_base_width=1e-3, tooth_tip_width=2e-3)
    with pytest.raises(ValueError, match="tooth_base_width"):
        ToothProfile(tooth_spacing=1e-3, tooth_base_width=2e-3)
    with pytest.raises(ValueError, match="integer multiple"):
        ToothProfile().teeth_per_period(3e-3)


def bodies(n, d, seed=0):
    rng = np.random.default_rng(seed)
    return [grain_outline(FourierDescriptors(), rng, diameter=float(x), spacing=d / 25)
            for x in lognormal_diameters(n, d, 0.15, rng)]


def assert_no_overlap(polys, gap, period=None):
    shifts = [0.0] if period is None else [-period, 0.0, period]
    sp = [shapely.Polygon(p) for p in polys]
    for i in range(len(polys)):
        for j in range(len(polys)):
            for s in shifts:
                if i == j and s == 0.0:
                    continue
                assert shapely.distance(sp[i], shapely.Polygon(polys[j] + [s, 0.0])) > gap * (1 - 1e-9) or i == j


def test_box_packing_is_non_overlapping_and_inside():
    b = bodies(12, 20e-6)
    box = BoxContainer(0.0, 100e-6, 0.0, 100e-6)
    gap = 2e-8
    pk = pack_grains(b, box, np.random.default_rng(3), gap=gap)
    out = pk.outlines(b)
    assert pk.reached_target
    assert_no_overlap(out, gap)
    allv = np.concatenate(out)
    assert allv.min() >= gap and allv.max() <= 100e-6 - gap
    assert pk.solid_fraction == pytest.approx(sum(polygon_area(x) for x in b) / 1e-8)


def test_periodic_layer_packing_respects_teeth_and_seam():
    d = 285e-6
    b = bodies(14, d, seed=2)
    prof = ToothProfile(tooth_height=0.3e-3, tooth_spacing=2e-3, tooth_base_width=0.6e-3, tooth_tip_width=0.1e-3)
    layer = LayerContainer(x0=0.0, period_length=2e-3, y0=0.0, thickness=0.9e-3, profile=prof,
                           block_thickness=0.3e-3, bottom_tooth_centre=0.5e-3, top_tooth_centre=1.5e-3)
    gap = 1e-3 * d
    pk = pack_grains(b, layer, np.random.default_rng(5), gap=gap)
    out = pk.outlines(b)
    assert ((pk.positions[:, 0] >= 0.0) & (pk.positions[:, 0] < 2e-3)).all()
    assert_no_overlap(out, gap, period=2e-3)
    for wall in layer.walls():  # the walls span three periods: all images are covered
        assert min(shapely.distance(wall, shapely.Polygon(o)) for o in out) > gap * (1 - 1e-9)
    free = 2e-3 * layer.top_base_y - layer.teeth_area
    assert pk.solid_fraction == pytest.approx(sum(polygon_area(x) for x in b) / free)


def test_layer_thickens_when_the_grains_cannot_fit():
    d = 285e-6
    b = bodies(6, d, seed=4)
    prof = ToothProfile(tooth_height=0.0, tooth_spacing=2e-3, tooth_base_width=1e-3, tooth_tip_width=0.0)
    grain_area = sum(polygon_area(x) for x in b)
    thickness = grain_area / 0.9 / 2e-3  # a solid fraction of 0.9 is out of reach
    layer = LayerContainer(x0=0.0, period_length=2e-3, y0=0.0, thickness=thickness, profile=prof,
                           block_thickness=0.3e-3, bottom_tooth_centre=0.5e-3, top_tooth_centre=1.5e-3)
    pk = pack_grains(b, layer, np.random.default_rng(0), gap=1e-3 * d, jam_iterations=40, thicken=0.05)
    assert not pk.reached_target
    assert layer.thickness > thickness
    assert pk.solid_fraction < 0.9
    assert_no_overlap(pk.outlines(b), 1e-3 * d, period=2e-3)


def test_box_that_cannot_hold_the_grains_raises():
    b = bodies(6, 40e-6)
    area = sum(polygon_area(x) for x in b)
    side = math.sqrt(area / 0.95)
    with pytest.raises(ValueError, match="box"):
        pack_grains(b, BoxContainer(0.0, side, 0.0, side), np.random.default_rng(0), gap=1e-8, jam_iterations=50)
