"""Parameter sweeps: a TOML study file -> one run folder per case -> one summary table + plot.

Study file::

    scene = "brazilian"
    title = "strength against cohesion"
    plot = { x = "c_bond", y = ["diametral_strength_pa"] }    # optional
    [base]            # parameters shared by every case
    platen_velocity = 0.25
    [vary]            # lists; the cases are their product (seed may be one of them)
    c_bond = [50e6, 100e6, 200e6]
    [tie]             # optional: parameters that follow a varied one, e.g. t_bond = c_bond
    t_bond = "c_bond"

``vary.preset`` runs each case from another preset of the scene (the oedometer's system sizes
are presets: reference, grains20, grains40). ``plot.x`` may name a summary value (n_grains).
An oedometer study plots the vertical stress and the damage at fixed strains across the sweep
(``plot.strains``, default 0.02, 0.04, 0.06) and overlays every case's curves.

Cases run one after the other (a later issue spreads them over a cluster); a case whose run
folder already holds a summary.json is not run again, so an interrupted sweep resumes.
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import shutil
import tomllib
from pathlib import Path

import numpy as np


def load_study(path: Path) -> dict:
    if not path.is_file():
        raise ValueError(f"study file {str(path)!r} does not exist")
    study = tomllib.loads(path.read_text())
    for key in ("scene", "vary"):
        if key not in study:
            raise ValueError(f"study file {path}: missing {key!r}")
    unknown = set(study) - {"scene", "title", "plot", "base", "vary", "tie", "preset"}
    if unknown:
        raise ValueError(f"study file {path}: unknown keys {sorted(unknown)}")
    for k, v in study["vary"].items():
        if not isinstance(v, list) or not v:
            raise ValueError(f"study file {path}: vary.{k} must be a non-empty list")
    return study


def cases(study: dict) -> list[dict]:
    names = list(study["vary"])
    out = []
    for combo in itertools.product(*(study["vary"][n] for n in names)):
        case = dict(study.get("base", {})) | dict(zip(names, combo))
        for target, source in study.get("tie", {}).items():
            case[target] = case[source]
        out.append(case)
    return out


def case_name(case: dict, names: list[str]) -> str:
    return "_".join(f"{n}={case[n]:g}" if isinstance(case[n], float) else f"{n}={case[n]}" for n in names)


def run_sweep(path: Path, out: Path, device: str | None = None, quiet: bool = False,
              preset: str | None = None) -> Path:
    from gouge_warp.scenarios import scene_class
    from gouge_warp.scenarios.runner import run_scene

    study = load_study(path)
    if preset is not None:
        study["preset"] = preset
    cls = scene_class(study["scene"])
    names = list(study["vary"])
    all_cases = cases(study)

    def configure(case):
        over = {k: v for k, v in case.items() if k != "preset"} | ({"device": device} if device else {})
        return cls.configure(case.get("preset", study.get("preset")), None, over)

    for case in all_cases:  # validate every case before running any
        configure(case)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    failed = []
    for i, case in enumerate(all_cases):
        run_dir = out / f"case_{i:03d}_{case_name(case, names)}"
        summary_file = run_dir / "summary.json"
        if not summary_file.exists():
            cfg = configure(case)
            if run_dir.exists():  # a case that failed or was cut off before: run it again whole
                print(f"  {run_dir.name} has no summary.json: running it again from the start", flush=True)
                shutil.rmtree(run_dir)
            print(f"[{i + 1}/{len(all_cases)}] {run_dir.name}", flush=True)
            try:
                run_scene(cls(cfg), run_dir, progress=False if quiet else None)
            except Exception as exc:  # noqa: BLE001 - one case's failure must not lose the others
                msg = f"{type(exc).__name__}: {exc}"
                print(f"  case failed (its folder keeps run.log and the series so far): {msg}", flush=True)
                failed.append(run_dir.name)
                rows.append({"case": run_dir.name} | {n: case[n] for n in names} | {"status": "failed",
                                                                                     "error": msg[:500]})
                continue
        summary = json.loads(summary_file.read_text())
        rows.append({"case": run_dir.name} | {n: case[n] for n in names} | {"status": "ok"} | {
            k: v for k, v in summary.items() if not isinstance(v, (dict, list))})
    table = out / "summary.csv"
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with open(table, "w", newline="") as f:
        w = csv.DictWriter(f, columns)
        w.writeheader()
        w.writerows(rows)
    done = [r for r in rows if r["status"] == "ok"]
    if done:
        plot_study(study, done, out)
        if study["scene"] == "oedometer":
            plot_oedometer_study(study, done, out)
    print(f"summary table: {table}")
    if failed:
        print(f"{len(failed)} of {len(rows)} cases failed: {', '.join(failed)} (see their run.log)")
    return table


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
        return _plot_cohort(study, rows, out)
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


def plot_oedometer_study(study: dict, rows: list[dict], out: Path) -> None:
    """Vertical stress and damage at fixed strains against the swept value: a table
    (study_strains.csv) and a figure (study_strains.png); and every case's stress- and
    damage-strain curves on one figure (study_curves.png)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gouge_warp.scenarios.oedometer import strain_from_height, values_at_strains

    spec = study.get("plot", {})
    x = spec.get("x", next(n for n in study["vary"] if n != "seed"))
    strains = [float(e) for e in spec.get("strains", [0.02, 0.04, 0.06])]
    xs = np.array([float(r[x]) for r in rows])
    order = np.argsort(xs)
    series = [np.genfromtxt(out / r["case"] / "series.csv", delimiter=",", names=True) for r in rows]
    strain = [strain_from_height(d["wall_height"], r.get("zero_load_height_m")) for d, r in zip(series, rows)]
    at = [values_at_strains(e, {"stress": d["vertical_stress"], "damage": d["damage"]}, strains)
          for e, d in zip(strain, series)]
    with open(out / "study_strains.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", x] + [f"stress_at_{e:g}_pa" for e in strains] + [f"damage_at_{e:g}" for e in strains])
        for r, a in zip(rows, at):
            w.writerow([r["case"], r[x]] + [a[e]["stress"] for e in strains] + [a[e]["damage"] for e in strains])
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


def _plot_cohort(study: dict, rows: list[dict], out: Path) -> None:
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
        stats.append(dict(size_ratio=float(rv), n=int(len(s)), mean_pa=float(s.mean()),
                          std_pa=float(s.std(ddof=1)) if len(s) > 1 else float("nan")))
    (out / "cohort.json").write_text(json.dumps(dict(weibull=fit, by_size=stats), indent=1) + "\n")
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
