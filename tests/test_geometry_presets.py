"""The scene samples: counts, invariants, determinism, validation, the CLI."""

import argparse
import json
import math

import numpy as np
import pytest

from gouge_warp.geometry import cli_sample
from gouge_warp.geometry.fourier import polygon_area
from gouge_warp.geometry.presets import brazilian_sample, make_sample, oedometer_sample, shear_sample
from gouge_warp.geometry.sample import Sample, load_sample_npz, sample_summary, save_sample_npz
from gouge_warp.geometry.validate import check_packing, check_sample

SMALL_SHEAR = dict(n_grains=12, subgrain_size=57e-6, layer_thickness=0.9e-3, tooth_height=0.3e-3,
                   tooth_base_width=0.6e-3, tooth_tip_width=0.1e-3)


@pytest.fixture(scope="module")
def brazilian():
    return brazilian_sample(seed=0)


@pytest.fixture(scope="module")
def oedometer():
    return oedometer_sample(seed=0)


@pytest.fixture(scope="module")
def gouge():
    """The full 70-grain reference gouge (~10 s), generated once for the module."""
    return shear_sample(seed=0)


def assert_contract(s: Sample):
    assert isinstance(s.polygons, list) and all(p.dtype == np.float64 and p.shape[1] == 2 for p in s.polygons)
    assert s.grain_id.dtype == np.int32 and s.grain_id.shape == (s.n_subgrains,)
    assert s.bonds.dtype == np.int32 and s.bonds.shape == (s.n_bonds, 2)
    assert s.bond_length.dtype == np.float64 and s.bond_length.shape == (s.n_bonds,)
    assert set(s.domain) == {"x0", "x1", "y0", "y1", "periodic_x"}
    assert len(s.grain_outlines) == s.grain_id.max() + 1
    for w in s.walls.values():
        assert w.dtype == np.float64 and polygon_area(w) > 0
    for p in s.polygons:  # no repeated closing vertex, no duplicate consecutive vertices
        assert not np.array_equal(p[0], p[-1])
        assert (np.hypot(*(np.roll(p, -1, axis=0) - p).T) > 0).all()


def test_brazilian_disc(brazilian):
    s = brazilian
    assert_contract(s)
    assert s.n_grains == 1
    assert 350 <= s.n_subgrains <= 450  # "about 400"
    assert 2.5 * s.n_subgrains < s.n_bonds < 3.0 * s.n_subgrains
    check_sample(s)
    r = np.hypot(*s.grain_outlines[0].T)
    assert r == pytest.approx(100e-6, rel=2e-4)
    top = s.grain_outlines[0][np.argmax(s.grain_outlines[0][:, 1])]
    assert abs(top[0]) < 1e-18 and s.domain["y1"] == pytest.approx(top[1])  # a vertex at each pole
    assert s.solid_fraction == 1.0 and s.walls == {}
    assert sum(polygon_area(p) for p in s.polygons) == pytest.approx(math.pi * 1e-8, rel=1e-12)


def test_oedometer_box(oedometer):
    s = oedometer
    assert_contract(s)
    assert s.n_grains == 10
    assert 1300 <= s.n_subgrains <= 1900  # ~160 per grain
    check_sample(s)
    check_packing(s, gap=0.5 * s.info["parameters"]["packing_gap"])
    area = sum(polygon_area(o) for o in s.grain_outlines)
    assert s.solid_fraction == pytest.approx(area / 1e-8)
    assert s.domain == dict(x0=0.0, x1=100e-6, y0=0.0, y1=100e-6, periodic_x=False)
    allv = np.concatenate(s.polygons)
    assert allv.min() > 0 and allv.max() < 100e-6


def test_gouge_counts_and_layer(gouge):
    s = gouge
    assert_contract(s)
    assert s.n_grains == 70
    assert 6000 <= s.n_subgrains <= 8000  # "about 7079"
    assert 2.4 * s.n_subgrains < s.n_bonds < 3.0 * s.n_subgrains
    assert 0.6 < s.solid_fraction < 0.8
    mean_vertices = np.mean([len(p) for p in s.polygons])
    assert 6 <= mean_vertices <= 10
    layer = s.info["layer"]
    assert layer["layer_thickness"] >= layer["requested_layer_thickness"] == 3e-3
    free = s.domain["x1"] * s.domain["y1"] - layer["teeth_area_per_period"]
    assert free == pytest.approx(layer["layer_thickness"] * 2e-3, rel=1e-12)
    assert s.solid_fraction == pytest.approx(sum(polygon_area(o) for o in s.grain_outlines) / free)
    assert s.info["timings"]["total"] < 60


def test_gouge_walls_span_one_period(gouge):
    s = gouge
    assert set(s.walls) == {"bottom_block", "top_block"}
    for name, w in s.walls.items():
        assert w[:, 0].min() == 0.0 and w[:, 0].max() == 2e-3
    assert s.walls["bottom_block"][:, 1].max() == pytest.approx(1e-3)  # tooth crest
    assert s.walls["top_block"][:, 1].min() == pytest.approx(s.domain["y1"] - 1e-3)


def test_gouge_tiles_bonds_and_packing(gouge):
    s = gouge
    metrics = check_sample(s)
    assert metrics["worst_area_error"] < 1e-10
    check_packing(s, gap=0.5 * s.info["parameters"]["packing_gap"])


def test_gouge_grains_cross_the_seam(gouge):
    s = gouge
    lo = np.array([o[:, 0].min() for o in s.grain_outlines])
    hi = np.array([o[:, 0].max() for o in s.grain_outlines])
    crossing = (lo < 0) | (hi > 2e-3)
    assert crossing.any()  # the seam is really periodic, and check_packing saw the images
    cx = np.array([p.mean(axis=0)[0] for p in s.polygons])
    assert cx.min() >= -1e-4 and cx.max() <= 2e-3 + 1e-4


def arrays(s: Sample):
    return [*s.polygons, s.grain_id, s.bonds, s.bond_length, *s.grain_outlines, *s.walls.values()]


def same(a: Sample, b: Sample) -> bool:
    xa, xb = arrays(a), arrays(b)
    return len(xa) == len(xb) and all(x.shape == y.shape and x.tobytes() == y.tobytes() for x, y in zip(xa, xb))


@pytest.mark.parametrize("scene, params", [("brazilian", {}), ("oedometer", {}), ("shear", SMALL_SHEAR)])
def test_same_seed_same_sample_different_seed_different_sample(scene, params):
    a = make_sample(scene, 5, **params)
    b = make_sample(scene, 5, **params)
    c = make_sample(scene, 6, **params)
    assert same(a, b)
    assert a.solid_fraction == b.solid_fraction
    assert not same(a, c)


def test_small_shear_sample_is_valid():
    s = make_sample("shear", 1, **SMALL_SHEAR)
    check_sample(s)
    check_packing(s, gap=0.5 * s.info["parameters"]["packing_gap"])
    assert s.domain["periodic_x"]


@pytest.mark.parametrize(
    "scene, params, name",
    [
        ("brazilian", dict(disc_diameter=-1.0), "disc_diameter"),
        ("brazilian", dict(subgrain_size=1.0), "subgrain_size"),
        ("brazilian", dict(lattice_noise=2.0), "lattice_noise"),
        ("brazilian", dict(sliver_fraction=0.9), "sliver_fraction"),
        ("brazilian", dict(outline_spacing=1e-9), "outline_spacing"),
        ("oedometer", dict(n_grains=0), "n_grains"),
        ("oedometer", dict(n_grains=2.5), "n_grains"),
        ("oedometer", dict(grain_diameter=80e-6), "grain_diameter"),
        ("oedometer", dict(size_spread=-0.1), "size_spread"),
        ("oedometer", dict(fourier_d2=0.9), "fourier_d2"),
        ("oedometer", dict(fourier_gamma=1.0), "fourier_gamma"),
        ("oedometer", dict(packing_gap=1e-12), "packing_gap"),
        ("oedometer", dict(n_grains=40), "n_grains"),
        ("oedometer", dict(box_height=1e-9), "box_height"),
        ("oedometer", dict(box_height=60e-6), "box_height"),  # too dense to pack
        ("shear", dict(tooth_tip_width=2e-3), "tooth_tip_width"),
        ("shear", dict(tooth_spacing=1.5e-3), "tooth_spacing"),
        ("shear", dict(period_length=0.5e-3), "period_length"),
        ("shear", dict(layer_thickness=0.0), "layer_thickness"),
        ("shear", dict(gap_ini=-1.0), "gap_ini"),
        ("shear", dict(seed=-3), "seed"),
    ],
)
def test_bad_values_name_the_parameter(scene, params, name):
    seed = params.pop("seed", 0)
    with pytest.raises(ValueError, match=name):
        make_sample(scene, seed, **params)


def test_unknown_parameter_is_refused():
    with pytest.raises(ValueError, match="unknown parameter.*grain_size"):
        make_sample("oedometer", 0, grain_size=1e-5)
    with pytest.raises(ValueError, match="scene"):
        make_sample("triaxial", 0)


def test_summary_and_npz_round_trip(brazilian, tmp_path):
    s = brazilian
    summ = sample_summary(s)
    assert {"n_grains", "n_subgrains", "n_bonds", "solid_fraction"} <= set(summ)
    json.dumps(summ)
    save_sample_npz(s, tmp_path / "s.npz")
    back = load_sample_npz(tmp_path / "s.npz")
    assert same(s, back) and back.domain == s.domain and back.info["seed"] == 0


def test_cli_writes_png_and_json(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog="gouge-warp")
    cli_sample.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["sample", "brazilian", "--seed", "2", "--out", str(tmp_path),
                              "--set", "subgrain_size=20e-6", "--set", "lattice_noise=0.2"])
    assert args.func(args) == 0
    data = json.loads((tmp_path / "sample.json").read_text())
    assert data["n_grains"] == 1 and 80 <= data["n_subgrains"] <= 120
    assert data["parameters"]["subgrain_size"] == 20e-6 and data["seed"] == 2
    assert {"n_bonds", "solid_fraction"} <= set(data)
    assert (tmp_path / "sample.png").stat().st_size > 10000
    assert "subgrains" in capsys.readouterr().out
    bad = parser.parse_args(["sample", "oedometer", "--out", str(tmp_path), "--set", "box_size=-1"])
    assert bad.func(bad) == 2
    assert "box_size" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("n_grains, box_size", [(20, 150e-6), (40, 200e-6)])
def test_larger_oedometer_boxes(n_grains, box_size):
    s = oedometer_sample(n_grains=n_grains, box_size=box_size, seed=0)
    assert s.n_grains == n_grains
    assert 130 * n_grains <= s.n_subgrains <= 190 * n_grains
    check_sample(s)
    check_packing(s, gap=0.5 * s.info["parameters"]["packing_gap"])
