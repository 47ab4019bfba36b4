"""Fourier grain outlines: descriptors, validation, shape measures."""

import math

import numpy as np
import pytest
import shapely

from gouge_warp.geometry.fourier import (
    FourierDescriptors,
    descriptor_stats,
    grain_outline,
    polygon_area,
    polygon_centroid,
    shape_descriptors,
)


def outline(desc=None, seed=0, diameter=100e-6, spacing=3e-6):
    return grain_outline(desc or FourierDescriptors(), np.random.default_rng(seed), diameter=diameter, spacing=spacing)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(d2=-0.01), "d2"),
        (dict(d2=0.5), "d2"),
        (dict(d3=0.31), "d3"),
        (dict(d8=0.2), "d8"),
        (dict(beta=0.5), "beta"),
        (dict(gamma=-7.0), "gamma"),
        (dict(n_max=1), "n_max"),
        (dict(n_max=2.5), "n_max"),
        (dict(d2=float("nan")), "d2"),
    ],
)
def test_bad_descriptor_names_parameter_and_range(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name} must be .*\[") as err:
        FourierDescriptors(**kwargs)
    assert name in str(err.value)


def test_amplitude_sum_is_bounded():
    with pytest.raises(ValueError, match="sum of all D_n"):
        FourierDescriptors(d2=0.4, d3=0.3, d8=0.1, beta=0.0, gamma=0.0, n_max=40)


def test_amplitudes_follow_the_power_laws():
    desc = FourierDescriptors(d2=0.1, d3=0.05, d8=0.02, beta=-1.0, gamma=-2.0, n_max=20)
    amp = desc.amplitudes()
    assert amp[0] == 0 and amp[1] == 0
    assert amp[2] == 0.1 and amp[3] == 0.05 and amp[8] == 0.02
    for n in range(4, 8):
        assert amp[n] == pytest.approx(0.05 * (n / 3) ** -1.0)
    for n in range(9, 21):
        assert amp[n] == pytest.approx(0.02 * (n / 8) ** -2.0)
    assert len(amp) == 21


def test_outline_is_a_valid_ccw_polygon_of_the_requested_size():
    d, spacing = 100e-6, 3e-6
    xy = outline(diameter=d, spacing=spacing)
    assert xy.dtype == np.float64 and xy.shape[1] == 2
    assert polygon_area(xy) == pytest.approx(math.pi * d * d / 4, rel=1e-12)
    assert np.abs(polygon_centroid(xy)).max() < 1e-12 * d
    assert shapely.Polygon(xy).is_valid
    edges = np.hypot(*(np.roll(xy, -1, axis=0) - xy).T)
    assert edges.mean() == pytest.approx(spacing, rel=0.1)
    assert edges.min() > 0.3 * spacing  # no near-duplicate vertices


def test_zero_descriptors_give_a_disc():
    d = 200e-6
    xy = grain_outline(FourierDescriptors.disc(), np.random.default_rng(0), diameter=d, spacing=d / 60,
                       start_angle=math.pi / 2, even=True)
    r = np.hypot(*xy.T)
    assert r.max() - r.min() < 1e-12 * d
    assert len(xy) % 2 == 0
    assert xy[0] == pytest.approx([0.0, r[0]], abs=1e-15)  # a vertex at the top pole
    s = shape_descriptors(xy)
    assert s["elongation"] < 1e-3
    assert s["circularity"] > 0.998
    assert s["convexity"] == pytest.approx(1.0, abs=1e-12)
    assert FourierDescriptors.disc().is_disc


def test_pure_d2_outline_has_the_expected_elongation():
    prev = -1.0
    for d2 in (0.0, 0.05, 0.1, 0.15, 0.2):
        xy = outline(FourierDescriptors(d2=d2, d3=0.0, d8=0.0), spacing=1e-6)
        e = shape_descriptors(xy)["elongation"]
        assert e == pytest.approx(2 * d2 / (1 + d2), abs=2e-3)
        assert e > prev
        prev = e


def test_d2_raises_elongation_monotonically_with_other_modes_present():
    means = []
    for d2 in (0.0, 0.05, 0.1, 0.15, 0.2, 0.3):
        desc = FourierDescriptors(d2=d2)
        rng = np.random.default_rng(7)  # same phases for every d2
        shapes = [grain_outline(desc, rng, diameter=100e-6, spacing=5e-6) for _ in range(30)]
        means.append(descriptor_stats(shapes)["elongation"]["mean"])
    assert all(b > a for a, b in zip(means, means[1:])), means


def test_roughness_lowers_circularity_and_convexity():
    smooth = descriptor_stats([outline(FourierDescriptors(d8=0.0), seed=s) for s in range(20)])
    rough = descriptor_stats([outline(FourierDescriptors(d8=0.06, gamma=-1.8), seed=s) for s in range(20)])
    assert rough["circularity"]["mean"] < smooth["circularity"]["mean"]
    assert rough["convexity"]["mean"] < smooth["convexity"]["mean"]


def test_default_grains_look_like_angular_gouge_grains():
    stats = descriptor_stats([outline(seed=s) for s in range(40)])
    assert 0.12 < stats["elongation"]["mean"] < 0.35
    assert 0.6 < stats["circularity"]["mean"] < 0.9
    assert 0.88 < stats["convexity"]["mean"] < 0.99


def test_same_seed_same_outline_different_seed_different_outline():
    a, b, c = outline(seed=3), outline(seed=3), outline(seed=4)
    assert a.tobytes() == b.tobytes()
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_shape_descriptors_of_known_shapes():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
    s = shape_descriptors(square)
    assert s["elongation"] == pytest.approx(0.0, abs=1e-12)
    assert s["circularity"] == pytest.approx(math.pi / 4)
    assert s["convexity"] == pytest.approx(1.0)
    rect = np.array([[0, 0], [2, 0], [2, 1], [0, 1.0]])
    assert shape_descriptors(rect)["elongation"] == pytest.approx(0.5)
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2.0]])
    assert shape_descriptors(ell)["convexity"] == pytest.approx(3 / 3.5)
