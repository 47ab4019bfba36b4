"""The reference disc's stress against strain at the loading rates run so far, on one figure:
the check that a slower rate follows the same curve (docs/brazilian.md, "Loading rate").

    python docs/plot_rate_comparison.py RUN_FOLDER [RUN_FOLDER ...] --out docs/results/X.png

Each folder's series.csv (its sigma_eq against the loaded diameter's strain, and against the
platen strain dashed) and its config.json (the rate, V1) give one curve; a run still going, or
stopped at its wall-time limit, gives the part it has. Prints, per run, sigma_eq at a few
strains of its rising branch (up to its peak), read off its own series by linear
interpolation, and its peak, so the numbers can be compared without the figure.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

STRAINS = (1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3, 8e-3)  # loaded-diameter strains of the printed table


def load(folder: Path) -> dict:
    with open(folder / "series.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    col = lambda name: np.array([float(r[name]) for r in rows])  # noqa: E731
    cfg = json.loads((folder / "config.json").read_text())
    params = cfg.get("parameters", cfg)
    return dict(name=folder.name, v1=float(params.get("platen_velocity", np.nan)), diameter=col("diameter_strain"),
                platen=col("axial_strain"), sigma=col("sigma_eq"), finished=(folder / "summary.json").exists())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--xmax", type=float, default=12e-3, help="largest strain drawn (the post-peak tails are long)")
    a = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [load(f) for f in a.folders]
    fig, ax = plt.subplots(figsize=(7, 4.5))
    print("sigma_eq (MPa) at loaded-diameter strain " + " ".join(f"{e:.0e}" for e in STRAINS))
    for r in runs:
        state = "" if r["finished"] else ", partial"
        line, = ax.plot(r["diameter"] * 1e3, r["sigma"] / 1e6, label=f"V1 = {r['v1']:g} m/s ({r['name']}{state})",
                        lw=2.5 if not r["finished"] else 1.2, zorder=3 if not r["finished"] else 2)
        ax.plot(r["platen"] * 1e3, r["sigma"] / 1e6, ls="--", lw=0.8, color=line.get_color())
        # the rising branch only, up to the peak: past it a disc that fails at once jumps in
        # strain, and interpolating across that jump would make up a stress
        k = int(np.argmax(r["sigma"]))
        rise_d, rise_s = r["diameter"][: k + 1], r["sigma"][: k + 1]
        reached = [np.interp(e, rise_d, rise_s) / 1e6 if e <= rise_d.max() else float("nan") for e in STRAINS]
        print(f"  V1 = {r['v1']:g} m/s{state}: " + " ".join(f"{s:7.1f}" for s in reached)
              + f"; peak {rise_s[-1] / 1e6:.1f} MPa at diameter strain {rise_d[-1]:.3e}")
    ax.set_xlim(0, a.xmax * 1e3)
    ax.set_xlabel("strain (1e-3): loaded diameter (solid), platen gap (dashed)")
    ax.set_ylabel("sigma_eq (MPa)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
