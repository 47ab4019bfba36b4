"""Post-processing: the Hondros solution and the fits used by the scenes."""

import math

import numpy as np
import pytest
from scipy import integrate

from gouge_warp.analysis import hondros_compliance, hondros_stresses, linear_slope, weibull_size_fit


@pytest.mark.parametrize("alpha", [0.02, 0.1, 0.3])
def test_hondros_centre_stress(alpha):
    sx, sy = hondros_stresses(0.0, alpha)
    assert sx == pytest.approx((2 / math.pi) * (math.sin(2 * alpha) - alpha), rel=1e-12)
    assert sy == pytest.approx(-(2 / math.pi) * (math.sin(2 * alpha) + alpha), rel=1e-12)


@pytest.mark.parametrize("alpha", [0.05, 0.2])
def test_hondros_horizontal_equilibrium(alpha):
    """Equilibrium of the half disc: the horizontal stress across the loaded diameter balances
    the horizontal part of the radial pressure on the two loaded arcs, 2 p R (1 - cos alpha)."""
    val, _ = integrate.quad(lambda r: hondros_stresses(r, alpha)[0], 0, 1, limit=200)
    assert val == pytest.approx(-(1 - math.cos(alpha)), rel=1e-6)


def test_hondros_compliance_grows_as_the_arc_narrows():
    """A narrower loaded arc concentrates the load: more shortening for the same force."""
    g = [hondros_compliance(a, 0.25) for a in (0.3, 0.1, 0.03)]
    assert g[0] < g[1] < g[2]


def test_linear_slope_and_weibull_fit_recover_known_values():
    x = np.linspace(0, 1e-2, 200)
    y = 5e9 * x * (1 - (x / 1.2e-2) ** 6)
    slope, _, _ = linear_slope(x, y)
    assert slope == pytest.approx(5e9, rel=0.01)
    r = np.array([10, 20, 40, 80.0])
    fit = weibull_size_fit(r, 3e8 * r ** (-2 / 6.0))
    assert fit["weibull_modulus"] == pytest.approx(6.0, rel=1e-9)


def test_weibull_fit_standard_error_is_the_regression_one():
    """The exponent's standard error is ordinary least squares' (checked against scipy's
    linregress) and the m range is -2 / (exponent -+ 2 SE)."""
    from scipy.stats import linregress

    rng = np.random.default_rng(1)
    r = np.repeat([10.0, 20.0, 40.0], 6)
    s = 4e8 * r ** (-2 / 8.0) * np.exp(rng.normal(0, 0.08, r.size))
    fit = weibull_size_fit(r, s)
    ref = linregress(np.log(r), np.log(s))
    assert fit["exponent"] == pytest.approx(ref.slope, rel=1e-12)
    assert fit["exponent_se"] == pytest.approx(ref.stderr, rel=1e-9)
    lo, hi = fit["weibull_modulus_range"]
    assert lo == pytest.approx(-2 / (ref.slope - 2 * ref.stderr)) and hi == pytest.approx(-2 / (ref.slope + 2 * ref.stderr))
    assert lo < fit["weibull_modulus"] < hi


def test_weibull_fit_line_at_a_size_with_its_standard_error():
    """The fitted line at a D/d beyond the data and its standard error: the prediction's
    variance g C g^T from the covariance C of numpy's least-squares fit, g = (x0, 1), times the
    value (d exp(u) = exp(u) du)."""
    rng = np.random.default_rng(2)
    r = np.repeat([10.0, 20.0, 40.0], 8)
    s = 4e8 * r ** (-2 / 8.0) * np.exp(rng.normal(0, 0.08, r.size))
    fit = weibull_size_fit(r, s, at=67.0)
    x, y = np.log(r), np.log(s)
    coef, unscaled = np.polyfit(x, y, 1, cov="unscaled")  # (A^T A)^-1
    resid = y - np.polyval(coef, x)
    cov = unscaled * (resid @ resid) / (r.size - 2)  # ordinary least squares' s^2 (A^T A)^-1
    g = np.array([math.log(67.0), 1.0])
    line = math.exp(coef @ g)
    assert fit["line_at_pa"] == pytest.approx(line, rel=1e-12)
    assert fit["line_se_pa"] == pytest.approx(line * math.sqrt(g @ cov @ g), rel=1e-9)
    assert "line_at_pa" not in weibull_size_fit(r, s)
