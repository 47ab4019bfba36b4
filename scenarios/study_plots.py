"""The figures of a study (a sweep, or tables merged from several): study.png for every scene,
the oedometer's fixed-strain table and curve figures, and a size cohort's strength against D/d
with its Weibull fit (cohort.json). Drawn from the finished rows of the summary table (and, for
the oedometer, each case's series.csv); nothing here runs a case.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from gouge_warp.io.atomic import atomic_write_csv, atomic_write_text


# what study.png shows when the study file names no plot.y
DEFAULT_PLOT_Y = {"brazilian": ["diametral_strength_pa"], "oedometer": ["final_stress_pa", "final_damage"],
                  "shear": ["steady_friction", "final_damage"]}


def plot_study(study: dict, rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(study["vary"])
    spec = study.get("plot", {})
    ys = spec.get("y", DEFAULT_PLOT_Y.get(study["scene"], ["diametral_strength_pa"]))
    ys = [ys] if isinstance(ys, str) else ys
    x = spec.get("x", next((n for n in names if n != "seed"), names[0]))
    if x == "size_ratio" or ("seed" in names and "subgrain_size" in names):
        return plot_cohort(study, rows, out)
    fig, axes = plt.subplots(1, len(ys), figsize=(5 * len(ys), 4), dpi=120, squeeze=False)
    for ax, y in zip(axes[0], ys):
        xs = np.array([r[x] for r in rows], float)
        vals = np.array([r.get(y, np.nan) for r in rows], float)
        order = np.argsort(xs)
        ax.plot(xs[order], vals[order], "o-")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.grid(alpha=0.3)
    fig.suptitle(study.get("title", ""))
    fig.tight_layout()
    fig.savefig(out / "study.png")
    plt.close(fig)


def plot_oedometer_study(study: dict, rows: list[dict], out: Path, case_dirs: dict | None = None) -> None:
    """Vertical stress and damage at fixed strains against the swept value: a table
    (study_strains.csv) and a figure (study_strains.png); and every case's stress- and
    damage-strain curves on one figure (study_curves.png). ``case_dirs``: each case's folder by its
    name (default: ``out / case``; merged tables keep their cases in the sources' folders)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gouge_warp.scenarios.oedometer import strain_from_height, values_at_strains

    spec = study.get("plot", {})
    # (an ensemble varies the seed alone, `run oedometer --seeds 0..7`: its members against
    # their seed; that cohort's last step stopped on StopIteration here, its members finished)
    x = spec.get("x", next((n for n in study["vary"] if n != "seed"), "seed"))
    strains = [float(e) for e in spec.get("strains", [0.02, 0.04, 0.06])]
    xs = np.array([float(r[x]) for r in rows])
    order = np.argsort(xs)
    case_dirs = case_dirs or {}
    series = [np.genfromtxt(case_dirs.get(r["case"], out / r["case"]) / "series.csv", delimiter=",", names=True)
              for r in rows]
    strain = [strain_from_height(d["wall_height"], r.get("zero_load_height_m")) for d, r in zip(series, rows)]
    at = [values_at_strains(e, {"stress": d["vertical_stress"], "damage": d["damage"]}, strains)
          for e, d in zip(strain, series)]
    atomic_write_csv(out / "study_strains.csv",
                     [["case", x] + [f"stress_at_{e:g}_pa" for e in strains] + [f"damage_at_{e:g}" for e in strains]]
                     + [[r["case"], r[x]] + [a[e]["stress"] for e in strains] + [a[e]["damage"] for e in strains]
                        for r, a in zip(rows, at)])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=120)
    for e in strains:
        st = np.array([a[e]["stress"] for a in at]) / 1e6
        dm = np.array([a[e]["damage"] for a in at])
        a1.plot(xs[order], st[order], "o-", label=f"strain {e:g}")
        a2.plot(xs[order], dm[order], "o-", label=f"strain {e:g}")
    for ax, name in ((a1, "vertical stress (MPa)"), (a2, "damage")):
        ax.set_xlabel(x)
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        if np.all(xs > 0) and xs.max() / xs.min() > 8:
            ax.set_xscale("log")
    fig.suptitle(study.get("title", ""))
    fig.tight_layout()
    fig.savefig(out / "study_strains.png")
    plt.close(fig)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), dpi=120)
    for r, data, eps in zip(rows, series, strain):
        label = f"{x} = {float(r[x]):g}"
        a1.plot(eps, data["vertical_stress"] / 1e6, label=label)
        a2.plot(eps, data["damage"], label=label)
    for ax, name in ((a1, "vertical stress (MPa)"), (a2, "damage")):
        ax.set_xlabel("vertical strain")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(study.get("title", ""))
    fig.tight_layout()
    fig.savefig(out / "study_curves.png")
    plt.close(fig)


def plot_cohort(study: dict, rows: list[dict], out: Path) -> None:
    """Strength against D/d for a cohort of realisations, with the Weibull size-law fit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gouge_warp.analysis import weibull_size_fit

    ratio = np.array([r["size_ratio"] for r in rows], float)
    strength = np.array([r["diametral_strength_pa"] for r in rows], float)
    fit = weibull_size_fit(ratio, strength)
    stats = []
    for rv in np.unique(ratio):
        s = strength[ratio == rv]
        std = float(s.std(ddof=1)) if len(s) > 1 else float("nan")
        entry = dict(size_ratio=float(rv), n=int(len(s)), mean_pa=float(s.mean()), std_pa=std,
                     sem_fraction=std / math.sqrt(len(s)) / float(s.mean()), min_pa=float(s.min()),
                     max_pa=float(s.max()))
        # what else goes with the size (docs/brazilian.md): the stiffness and the failure strain
        for key in ("young_modulus_pa", "first_failure_strain"):
            v = np.array([float(r[key]) if r.get(key) not in (None, "") else np.nan
                          for r, rr in zip(rows, ratio) if rr == rv])
            if np.isfinite(v).any():
                entry[f"mean_{key}"] = float(np.nanmean(v))
        stats.append(entry)
    atomic_write_text(out / "cohort.json", json.dumps(dict(weibull=fit, by_size=stats), indent=1) + "\n")
    fig, ax = plt.subplots(figsize=(5, 4), dpi=120)
    ax.loglog(ratio, strength / 1e6, "o", alpha=0.5, label="realisations")
    ax.errorbar([s["size_ratio"] for s in stats], [s["mean_pa"] / 1e6 for s in stats],
                yerr=[0 if math.isnan(s["std_pa"]) else s["std_pa"] / 1e6 for s in stats], fmt="s-", label="mean, std")
    xx = np.linspace(ratio.min(), ratio.max(), 50)
    ax.loglog(xx, fit["prefactor_pa"] * xx ** fit["exponent"] / 1e6, "--",
              label=f"fit (D/d)^(-2/m), m = {fit['weibull_modulus']:.2f}")
    ax.set_xlabel("D / d")
    ax.set_ylabel("diametral strength (MPa)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "study.png")
    plt.close(fig)
