"""Post-processing of scene curves: the Hondros back-analysis of a disc's Young's modulus, peak
and linear-part detection, and the Weibull size law of a cohort.

Hondros (1959) gives the stresses along the loaded diameter of an elastic disc of radius R
loaded by a pressure p over two opposite arcs of half-angle alpha (P = 2 alpha R p per unit
depth). With rho = r / R, compression negative:

    s_x(rho) =  (2p/pi) [ (1 - rho^2) sin 2a / (1 - 2 rho^2 cos 2a + rho^4) - atan((1 + rho^2)/(1 - rho^2) tan a) ]
    s_y(rho) = -(2p/pi) [ (1 - rho^2) sin 2a / (1 - 2 rho^2 cos 2a + rho^4) + atan((1 + rho^2)/(1 - rho^2) tan a) ]

The shortening of the loaded diameter is the integral of the vertical strain along it. In plane
strain eps_y = ((1 - nu^2) s_y - nu (1 + nu) s_x) / E, so

    dD = (P / E) * g(alpha, nu),  g = (1/alpha) int_0^1 ((1 - nu^2)(-s_y/p) + nu (1 + nu) s_x/p) drho

and from the slope S = P / dD of the linear part, E = S g(alpha, nu). Assumptions (recorded in
every summary): plane strain, an isotropic linear-elastic disc, Poisson ratio nu, loaded arc
2 alpha.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate


def _hondros_terms(rho, alpha):
    a = (1 - rho**2) * math.sin(2 * alpha) / (1 - 2 * rho**2 * math.cos(2 * alpha) + rho**4)
    b = np.arctan((1 + rho**2) / np.maximum(1 - rho**2, 1e-300) * math.tan(alpha))
    return a, b


def hondros_stresses(rho, alpha: float):
    """(s_x / p, s_y / p) along the loaded diameter at rho = r / R (compression negative)."""
    a, b = _hondros_terms(np.asarray(rho, dtype=float), alpha)
    return (2 / math.pi) * (a - b), -(2 / math.pi) * (a + b)


def hondros_compliance(alpha: float, nu: float) -> float:
    """g(alpha, nu) with dD = P g / E (plane strain; P per unit depth)."""
    if not (0 < alpha < math.pi / 2):
        raise ValueError(f"loaded half-angle alpha must be in (0, pi/2) rad, got {alpha!r}")
    if not (-1 < nu < 0.5):
        raise ValueError(f"Poisson ratio nu must be in (-1, 0.5), got {nu!r}")

    def integrand(rho):
        sx, sy = hondros_stresses(rho, alpha)
        return (1 - nu**2) * (-sy) + nu * (1 + nu) * sx

    val, _ = integrate.quad(integrand, 0.0, 1.0, limit=200, points=[1 - 1e-6])
    # dD = 2 R int eps dr-ish: dD = 2R * int_0^1 (-eps_y) drho, with p = P / (2 alpha R)
    return val / alpha


def linear_slope(x: np.ndarray, y: np.ndarray, lo: float = 0.2, hi: float = 0.6) -> tuple[float, float, float]:
    """Least-squares slope of y(x) over lo..hi of the pre-peak curve's peak value.

    Returns (slope, x_from, x_to). NaN slope when fewer than 3 points fall in the window.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(y) < 3:
        return float("nan"), float("nan"), float("nan")
    k = int(np.nanargmax(y))
    xs, ys = x[: k + 1], y[: k + 1]
    sel = (ys >= lo * y[k]) & (ys <= hi * y[k])
    if sel.sum() < 3:
        return float("nan"), float("nan"), float("nan")
    slope = np.polyfit(xs[sel], ys[sel], 1)[0]
    return float(slope), float(xs[sel].min()), float(xs[sel].max())


def young_modulus_hondros(strain: np.ndarray, sigma_eq: np.ndarray, alpha: float, nu: float) -> dict:
    """Equivalent Young's modulus of a disc from its sigma_eq (= P / D, Pa) - strain (= dD / D) curve.

    P / dD = sigma_eq / strain, so E = slope * g(alpha, nu).
    """
    slope, x0, x1 = linear_slope(strain, sigma_eq)
    g = hondros_compliance(alpha, nu)
    return dict(young_modulus_pa=slope * g, linear_slope_pa=slope, fit_strain_from=x0, fit_strain_to=x1,
                assumptions=dict(model="Hondros (1959), plane strain, isotropic linear-elastic disc",
                                 poisson_ratio=nu, loaded_half_angle_rad=alpha, compliance_factor=g,
                                 fit_window="20-60 % of the peak stress, before the peak"))


def weibull_size_fit(size_ratio: np.ndarray, strength: np.ndarray, at: float | None = None) -> dict:
    """Fit sigma_f = A (D/d)^(-2/m) by least squares in log-log; returns m and A, the exponent
    -2/m with its standard error (from the residuals; NaN with fewer than three points), and the
    m that the exponent +-2 standard errors give (an approximate 95 % range). With ``at`` (a D/d)
    also the fitted line there, ``line_at_pa``, and its standard error ``line_se_pa`` (from the
    fit's covariance, s^2 (1/n + (x0 - mean x)^2 / Sxx) in log, times the value).

    A negative fitted exponent -2/m means strength falls with D/d (m > 0)."""
    x, y = np.log(np.asarray(size_ratio, float)), np.log(np.asarray(strength, float))
    nan = float("nan")
    if len(np.unique(x)) < 2:
        return dict(weibull_modulus=nan, prefactor_pa=nan, exponent=nan, exponent_se=nan, weibull_modulus_range=[nan, nan])
    b, a = np.polyfit(x, y, 1)
    m = -2.0 / b if b != 0 else float("inf")
    se = s2 = nan
    sxx = float((x - x.mean()) @ (x - x.mean()))
    if len(x) > 2:
        resid = y - (a + b * x)
        s2 = float(resid @ resid / (len(x) - 2))
        se = float(math.sqrt(s2 / sxx))
    lo, hi = sorted(float(-2.0 / e) if e != 0 else float("inf") for e in (b - 2 * se, b + 2 * se)) if se == se else (nan, nan)
    out = dict(weibull_modulus=float(m), prefactor_pa=float(math.exp(a)), exponent=float(b), exponent_se=se,
               weibull_modulus_range=[lo, hi])
    if at is not None:
        x0 = math.log(at)
        line = math.exp(a + b * x0)
        out |= dict(line_at_pa=line, line_se_pa=line * math.sqrt(s2 * (1.0 / len(x) + (x0 - x.mean()) ** 2 / sxx)))
    return out
