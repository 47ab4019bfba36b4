"""Whether the Brazilian size effect flattens towards fine subgrains: the power law fitted to the
coarser sizes, extrapolated to the finest, against the finest size's own mean.

    python docs/size_extrapolation_check.py docs/results/brazilian-size-cohort-cpu [--finest 3e-6]

The table is a sweep's (or a merge's) summary.csv with the finished realisations of every size.
The fit is ordinary least squares of log strength on log D/d over every realisation of the
sizes other than the finest (gouge_warp.analysis.weibull_size_fit, cohort.json's fit); the
extrapolation's standard error comes from the fit's covariance, the finest mean's from its own
scatter, and the two are independent (different discs), so the difference is judged against
sqrt(se_line^2 + se_mean^2). Also printed: the fit over all sizes (its Weibull modulus
m = -2 / exponent), where the finest mean lies against that line, and the local exponent
between each pair of neighbouring sizes (from their log means), which a single power law keeps
the same.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from gouge_warp.analysis import weibull_size_fit
from gouge_warp.scenarios.sweep_merge import read_rows


def rows_of(path: Path) -> list[dict]:
    """The finished realisations of a sweep's summary.csv (or its folder)."""
    return [r for r in read_rows(path) if r.get("status") == "ok"]


def check(rows: list[dict], finest: float | None = None, value: str = "diametral_strength_pa") -> dict:
    size = np.array([float(r["subgrain_size"]) for r in rows])
    ratio = np.array([float(r["size_ratio"]) for r in rows])
    strength = np.array([float(r[value]) for r in rows])
    finest = float(size.min()) if finest is None else finest
    fine = np.isclose(size, finest, rtol=1e-9)
    if fine.sum() < 2 or len(set(size[~fine])) < 2:
        raise ValueError("need at least two realisations of the finest size and two coarser sizes")
    at_ratio = float(ratio[fine][0])
    mean = float(strength[fine].mean())
    se_mean = float(strength[fine].std(ddof=1)) / math.sqrt(int(fine.sum()))
    out = dict(finest_m=finest, size_ratio=at_ratio, n_finest=int(fine.sum()), finest_mean_pa=mean,
               finest_sem_pa=se_mean, n_by_size={f"{s:g}": int(np.isclose(size, s).sum()) for s in sorted(set(size))})
    for name, sel in (("coarser", ~fine), ("all", np.ones_like(fine))):
        f = weibull_size_fit(ratio[sel], strength[sel], at=at_ratio)
        diff = mean - f["line_at_pa"]
        sigma = math.hypot(f["line_se_pa"], se_mean) if name == "coarser" else None
        out[name] = dict(exponent=f["exponent"], exponent_se=f["exponent_se"], weibull_modulus=f["weibull_modulus"],
                         line_at_finest_pa=f["line_at_pa"], line_se_pa=f["line_se_pa"], finest_minus_line_pa=diff,
                         relative=diff / f["line_at_pa"], difference_in_se=(diff / sigma) if sigma else None)
    # the local exponent between neighbouring sizes, from the log of each size's mean (its
    # standard error sem / mean): a single power law has the same exponent between every pair
    by = sorted(set(ratio))
    logm = {v: (math.log(strength[ratio == v].mean()),
                strength[ratio == v].std(ddof=1) / math.sqrt((ratio == v).sum()) / strength[ratio == v].mean())
            for v in by}
    out["local"] = [dict(from_ratio=float(u), to_ratio=float(v),
                         exponent=(logm[v][0] - logm[u][0]) / math.log(v / u),
                         exponent_se=math.hypot(logm[u][1], logm[v][1]) / math.log(v / u))
                    for u, v in zip(by, by[1:])]
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("table", type=Path, help="a summary.csv, or the folder that holds it")
    p.add_argument("--finest", type=float, default=None, help="the finest subgrain size, m (default: the smallest)")
    p.add_argument("--value", default="diametral_strength_pa")
    a = p.parse_args(argv)
    r = check(rows_of(a.table), a.finest, a.value)
    print(f"realisations by subgrain size (m): {r['n_by_size']}")
    print(f"finest (d = {r['finest_m']:g} m, D/d = {r['size_ratio']:.1f}): mean {r['finest_mean_pa'] / 1e6:.1f} "
          f"+- {r['finest_sem_pa'] / 1e6:.1f} MPa (standard error), n = {r['n_finest']}")
    for name, label in (("coarser", "fit over the coarser sizes"), ("all", "fit over all sizes")):
        f = r[name]
        line = (f"{label}: exponent {f['exponent']:.3f} +- {f['exponent_se']:.3f}, m = {f['weibull_modulus']:.1f}; "
                f"line at the finest {f['line_at_finest_pa'] / 1e6:.1f} +- {f['line_se_pa'] / 1e6:.1f} MPa; "
                f"finest mean - line {f['finest_minus_line_pa'] / 1e6:+.1f} MPa ({100 * f['relative']:+.1f} %)")
        if f["difference_in_se"] is not None:
            line += f", {f['difference_in_se']:.2f} standard errors of the difference"
        print(line)
    for f in r["local"]:
        print(f"local exponent D/d {f['from_ratio']:.1f} -> {f['to_ratio']:.1f}: {f['exponent']:.3f} +- "
              f"{f['exponent_se']:.3f} (m = {-2 / f['exponent']:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
