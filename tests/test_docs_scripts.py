"""The analysis scripts that docs/ quotes numbers from, on tables with known answers."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"


def load(name):
    spec = importlib.util.spec_from_file_location(name, DOCS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def cohort_rows(sizes, n, exponent, finest_factor=1.0, scatter=0.0, seed=0):
    """Realisations of sigma = 3e8 (D/d)^exponent (the finest size times finest_factor), with a
    lognormal scatter; D = 200 um."""
    rng = np.random.default_rng(seed)
    rows = []
    for d in sizes:
        ratio = 200e-6 / d
        for _ in range(n):
            s = 3e8 * ratio**exponent * math.exp(scatter * rng.standard_normal())
            if d == min(sizes):
                s *= finest_factor
            rows.append(dict(subgrain_size=str(d), size_ratio=str(ratio), diametral_strength_pa=str(s), status="ok"))
    return rows


def test_an_exact_power_law_extrapolates_to_the_finest_mean():
    mod = load("size_extrapolation_check")
    r = mod.check(cohort_rows([20e-6, 10e-6, 5e-6, 3e-6], 3, -0.2, scatter=1e-9))
    for name in ("coarser", "all"):
        assert r[name]["exponent"] == pytest.approx(-0.2, abs=1e-6)
        assert r[name]["weibull_modulus"] == pytest.approx(10.0, rel=1e-4)
        assert abs(r[name]["relative"]) < 1e-6
    assert [f["exponent"] for f in r["local"]] == pytest.approx([-0.2] * 3, abs=1e-6)


def test_a_flattening_at_the_finest_size_is_resolved_and_scatter_alone_is_not():
    mod = load("size_extrapolation_check")
    sizes = [20e-6, 10e-6, 5e-6, 3e-6]
    flat = mod.check(cohort_rows(sizes, 40, -0.2, finest_factor=1.10, scatter=0.05, seed=1))
    assert flat["coarser"]["difference_in_se"] > 3  # 10 % high against ~1-2 % standard errors
    assert flat["coarser"]["relative"] == pytest.approx(0.10, abs=0.04)
    # only the last pair of sizes flattens: ln(1.1) / ln(5 / 3) = 0.187 less steep
    last = flat["local"][-1]
    assert last["exponent"] + 0.2 == pytest.approx(math.log(1.1) / math.log(5 / 3), abs=3 * last["exponent_se"])
    same = [mod.check(cohort_rows(sizes, 40, -0.2, scatter=0.05, seed=s))["coarser"]["difference_in_se"]
            for s in range(20)]
    assert np.mean(np.abs(same) < 2) >= 0.8  # |z| < 2 about 95 % of the time for a true power law


def test_the_finest_size_needs_two_realisations():
    mod = load("size_extrapolation_check")
    rows = cohort_rows([20e-6, 10e-6, 3e-6], 3, -0.2, scatter=0.01)
    rows = [r for r in rows if r["subgrain_size"] != "3e-06"] + [rows[-1]]
    with pytest.raises(ValueError, match="two realisations"):
        mod.check(rows)


def test_the_oedometer_table_reads_the_last_loading_of_a_collapsed_packing():
    """A packing loaded, collapsed (the strain restarts at zero) and loaded again: the table reads
    the second loading only, by interpolation, and leaves out strains it did not reach."""
    mod = load("plot_oedometer_references")
    first = np.linspace(0.0, 0.004, 5)
    second = np.linspace(0.0, 0.05, 51)
    e = np.concatenate([first, second])
    stress = np.concatenate([9e9 * first, 1e9 * second])  # the first loading ten times stiffer
    damage = np.concatenate([np.zeros(5), 0.02 * second])
    rows = mod.table({"vertical_strain": e, "vertical_stress": stress, "damage": damage})
    assert [r[0] for r in rows] == list(mod.STRAINS)
    assert rows[1][1] == pytest.approx(2e7) and rows[1][2] == pytest.approx(4e-4)
    assert rows[4][1] == pytest.approx(5e7)
    assert rows[5] == (0.06, None, None)
