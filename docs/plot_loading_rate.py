"""Strength and modulus of the reference disc against the loading rate, from finished run
folders (a sweep's case folders and single runs alike): the convergence check of
docs/brazilian.md, "Loading rate", on a log axis down to the specified 1 mm/s.

    python docs/plot_loading_rate.py RUN_FOLDER [RUN_FOLDER ...] --out docs/results/X.png

The converged value is the mean over the runs at or below --converged-below (m/s); each run's
distance from it is printed, with its steps and wall time, and the figure shades the
--tolerance band (2 %) around it. Writes a CSV of the table beside the PNG.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

COLUMNS = ("platen_velocity", "diametral_strength_pa", "young_modulus_pa", "young_modulus_platen_pa",
           "first_failure_strain", "final_damage", "end_reason", "steps", "wall_time_s", "device")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--converged-below", type=float, default=0.1, help="runs at or below this V1 (m/s) "
                    "make the converged value")
    ap.add_argument("--tolerance", type=float, default=0.02)
    a = ap.parse_args(argv)
    rows = []
    for folder in a.folders:
        s = json.loads((folder / "summary.json").read_text())  # finished runs only: a strength needs its peak
        rows.append({k: s.get(k) for k in COLUMNS} | {"folder": str(folder)})
    rows.sort(key=lambda r: -r["platen_velocity"])
    v = np.array([r["platen_velocity"] for r in rows])
    slow = v <= a.converged_below
    if not slow.any():
        raise SystemExit(f"no run at or below --converged-below = {a.converged_below} m/s")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, key, label in ((axes[0], "diametral_strength_pa", "diametral strength (MPa)"),
                           (axes[1], "young_modulus_pa", "E, loaded diameter (GPa)")):
        y = np.array([r[key] for r in rows])
        ref = float(y[slow].mean())
        scale = 1e6 if key == "diametral_strength_pa" else 1e9
        ax.axhspan(ref * (1 - a.tolerance) / scale, ref * (1 + a.tolerance) / scale, color="0.9",
                   label=f"mean at V1 <= {a.converged_below:g} m/s, +-{100 * a.tolerance:g} %")
        ax.semilogx(v, y / scale, "o-")
        ax.set_xlabel("V1, each platen (m/s)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        for r in rows:
            r[f"{key}_vs_converged"] = r[key] / ref - 1.0
    fig.tight_layout()
    a.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(a.out, dpi=120)
    with open(a.out.with_suffix(".csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        print(f"V1 {r['platen_velocity']:g} m/s: strength {r['diametral_strength_pa'] / 1e6:.2f} MPa "
              f"({100 * r['diametral_strength_pa_vs_converged']:+.2f} %), E {r['young_modulus_pa'] / 1e9:.2f} GPa "
              f"({100 * r['young_modulus_pa_vs_converged']:+.2f} %), ended {r['end_reason']}, {r['steps']} steps, "
              f"{r['wall_time_s']:.0f} s on {r['device']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
