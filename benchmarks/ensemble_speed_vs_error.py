"""Speed against error on an ensemble: each variant is a cohort of sample seeds, compared with the
reference cohort by its mean and the standard error of that mean.

    python benchmarks/ensemble_speed_vs_error.py --scene shear --preset small --seeds 0..3 \
        --set shear_velocity=1.0 --device cpu --workers 2
    python benchmarks/ensemble_speed_vs_error.py --scene shear --seeds 0..19 --device cuda --batch 20

One small sample does not converge (docs/speed_vs_error.md: a 1.4 % change of dt moved one
run's peak friction from 0.38 to 0.89), so a variant's error is only meaningful against the
spread of the realisations: a difference of means is "resolved" when it exceeds twice its
standard error (sqrt(sem_variant^2 + sem_reference^2)). Every cohort is `gouge-warp run SCENE
--seeds ...` (scenarios/sweep.py run_cohort: batched with --batch, over local Dask workers with
--workers), so the members' folders, cohort_stats and cohort_curves are those of that command.

Axes (one at a time from the preset, every cohort with the --set values): dt_safety 0.5, 0.7
(the default), 1.0 against the reference dt_safety 0.25, and float32 at the default dt. Writes
benchmarks/results/ensemble_speed_vs_error.json (appended), _<scene>.md and _<scene>.png (the
mean friction curves with their standard-error bands, and error against cost with error bars).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS, append_records, base_record  # noqa: E402

VARIANTS = {
    "shear": (("reference", dict(dt_safety=0.25)), ("dt_safety=0.5", dict(dt_safety=0.5)),
              ("default", dict()), ("dt_safety=1.0", dict(dt_safety=1.0)),
              ("float32", dict(precision="float32"))),
}
METRICS = {"shear": ("peak_friction", "steady_friction", "final_damage")}
CURVE = {"shear": ("shear_displacement", "friction")}


def run_variant(scene, name, over, args, base, work: Path) -> dict:
    from gouge_warp.scenarios.sweep import parse_seeds, run_cohort

    out = work / name.replace("=", "_")
    t = time.perf_counter()
    run_cohort(scene, parse_seeds(args.seeds), out, base | over, preset=args.preset, device=args.device,
               quiet=True, workers=args.workers, batch=args.batch)
    wall = time.perf_counter() - t
    stats = json.loads((out / "cohort_stats.json").read_text())
    curves = np.genfromtxt(out / "cohort_curves.csv", delimiter=",", names=True) if (
        out / "cohort_curves.csv").exists() else None
    return dict(name=name, over=over, out=out, stats=stats, curves=curves, wall_s=wall)


def compare(v, ref, scene) -> dict:
    rec = dict(variant=v["name"], overrides=v["over"], n_finished=v["stats"]["n_finished"],
               failed=v["stats"]["failed"], cohort_wall_time_s=v["wall_s"],
               member_wall_time_s=v["stats"]["values"]["wall_time_s"]["mean"],
               steps_mean=v["stats"]["values"]["steps"]["mean"])
    rec["cost_ratio"] = ref["stats"]["values"]["wall_time_s"]["mean"] / rec["member_wall_time_s"]
    # steps do not depend on what else the machine was doing; wall times do
    rec["step_ratio"] = ref["stats"]["values"]["steps"]["mean"] / rec["steps_mean"]
    for key in METRICS[scene]:
        a, b = v["stats"]["values"].get(key), ref["stats"]["values"].get(key)
        if a is None or b is None:
            continue
        diff = a["mean"] - b["mean"]
        sem = math.hypot(a["sem"], b["sem"])
        rec[key] = dict(mean=a["mean"], sem=a["sem"], reference_mean=b["mean"], reference_sem=b["sem"],
                        difference=diff, difference_sem=sem, relative_difference=diff / b["mean"] if b["mean"] else None,
                        resolved=bool(abs(diff) > 2 * sem))
    x, y = CURVE[scene]
    if v["curves"] is not None and ref["curves"] is not None:
        cv, cr = v["curves"], ref["curves"]
        top = min(cv[x][-1], cr[x][-1])
        grid = np.linspace(max(cv[x][0], cr[x][0]), top, 200)
        m = np.interp(grid, cv[x], cv[f"{y}_mean"])
        r = np.interp(grid, cr[x], cr[f"{y}_mean"])
        e = np.hypot(np.interp(grid, cv[x], cv[f"{y}_sem"]), np.interp(grid, cr[x], cr[f"{y}_sem"]))
        # (friction is NaN where a member's block lost the gouge: those points are left out)
        ok = np.isfinite(m) & np.isfinite(r) & np.isfinite(e)
        m, r, e = m[ok], r[ok], e[ok]
        rec[f"{y}_curve_points"] = int(ok.sum())
        rec[f"{y}_curve_l2"] = float(np.linalg.norm(m - r) / max(np.linalg.norm(r), 1e-300))
        # the same norm of the standard error: a curve difference below it is not resolved
        rec[f"{y}_curve_sem_l2"] = float(np.linalg.norm(e) / max(np.linalg.norm(r), 1e-300))
    return rec


def table(records, scene) -> str:
    head = ["variant", "members", "mean steps", "reference steps / steps", "member wall time (s)"]
    for key in METRICS[scene]:
        head += [f"{key} mean +- sem", "difference +- sem"]
    head += ["friction curve l2 % (its sem %)"]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in records:
        cells = [r["variant"], str(r["n_finished"]) + (f" (failed {r['failed']})" if r["failed"] else ""),
                 f"{r['steps_mean']:.0f}", f"{r['step_ratio']:.2f}", f"{r['member_wall_time_s']:.0f}"]
        for key in METRICS[scene]:
            s = r.get(key)
            if s is None:
                cells += ["-", "-"]
                continue
            cells += [f"{s['mean']:.3f} +- {s['sem']:.3f}",
                      f"{s['difference']:+.3f} +- {s['difference_sem']:.3f}" + (" (resolved)" if s["resolved"] else "")]
        y = CURVE[scene][1]
        cells.append(f"{100 * r[f'{y}_curve_l2']:.1f} ({100 * r[f'{y}_curve_sem_l2']:.1f})" if f"{y}_curve_l2" in r
                     else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(results, records, scene, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, y = CURVE[scene]
    fig, (a0, a1) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=120)
    for v in results:
        c = v["curves"]
        if c is None:
            continue
        a0.fill_between(c[x], c[f"{y}_mean"] - c[f"{y}_sem"], c[f"{y}_mean"] + c[f"{y}_sem"], alpha=0.2)
        a0.plot(c[x], c[f"{y}_mean"], lw=1.4 if v["name"] == "reference" else 1.0, label=v["name"])
    a0.set_xlabel(f"{x} (m)")
    a0.set_ylabel(f"mean {y}")
    a0.set_title("bands: +- 1 standard error; gaps: a member's block off the gouge", fontsize=8)
    a0.grid(alpha=0.3)
    a0.legend(fontsize=8)
    key = METRICS[scene][1]
    for r in records:
        s = r.get(key)
        if s is None:
            continue
        a1.errorbar(r["step_ratio"], s["difference"], yerr=2 * s["difference_sem"], fmt="o", capsize=3)
        a1.annotate(r["variant"], (r["step_ratio"], s["difference"]), fontsize=7, xytext=(4, 4),
                    textcoords="offset points")
    a1.axhline(0.0, color="0.5", lw=0.8)
    a1.set_xscale("log")
    a1.set_xlabel("speed-up against the reference (its mean steps / the variant's)")
    a1.set_ylabel(f"{key}: mean - reference mean")
    a1.set_title("bars: 2 standard errors of the difference", fontsize=8)
    a1.grid(alpha=0.3, which="both")
    fig.suptitle(title, fontsize=9, y=0.995)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="shear", choices=sorted(VARIANTS))
    p.add_argument("--preset", default="small")
    p.add_argument("--seeds", default="0..3")
    p.add_argument("--device", default="cpu")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--batch", type=int, default=None)
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--work", default="runs/ensemble_speed_vs_error")
    p.add_argument("--only", nargs="*", default=None, help="variant names to run (the reference always runs)")
    p.add_argument("--no-save", action="store_true")
    a = p.parse_args(argv)
    from gouge_warp.config import parse_set
    from gouge_warp.device import device_description, resolve_device

    device = resolve_device(a.device)
    base = dict(parse_set(a.sets)) | {"snapshot_every": 0, "vtk": False}
    work = Path(a.work) / f"{a.scene}-{a.preset}-{device.replace(':', '')}"
    results = []
    for name, over in VARIANTS[a.scene]:
        if a.only is not None and name != "reference" and name not in a.only:
            continue
        print(f"{name}: cohort {a.seeds}", flush=True)
        results.append(run_variant(a.scene, name, over, a, base, work))
    ref = results[0]
    desc = device_description(device)
    records = [base_record("ensemble_speed_vs_error", desc) | dict(
        scene=a.scene, preset=a.preset, seeds=a.seeds, sets={k: str(v) for k, v in parse_set(a.sets).items()},
        batch=a.batch, workers=a.workers) | compare(v, ref, a.scene) for v in results]
    md = table(records, a.scene)
    print(md)
    if not a.no_save:
        for r in records:
            r["overrides"] = {k: str(v) for k, v in r["overrides"].items()}
        append_records("ensemble_speed_vs_error", records)
        head = (f"{desc}; seeds {a.seeds}, preset {a.preset}, settings {base}; commit {records[0]['commit']}; "
                f"command: {records[0]['command']}\n\n")
        (RESULTS / f"ensemble_speed_vs_error_{a.scene}.md").write_text(head + md)
        plot(results, records, a.scene, RESULTS / f"ensemble_speed_vs_error_{a.scene}.png",
             f"{a.scene} {a.preset}, seeds {a.seeds}, {desc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
