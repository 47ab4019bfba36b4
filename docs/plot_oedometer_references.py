"""The oedometer reference runs' vertical stress and damage against strain on one figure, and the
table docs/shear_and_oedometer.md quotes (stress and damage at 1 % steps of strain).

    python docs/plot_oedometer_references.py FOLDER[=LABEL] ... --out FIGURE.png

Each FOLDER is a run folder (its series.csv). The curve is the run's last loading, the records
after the last one at which the vertical strain fell (a packing that collapsed is unloaded and
its zero-load height searched again: the strain restarts from zero there, docs/
shear_and_oedometer.md), read by linear interpolation of its own records.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

STRAINS = (0.01, 0.02, 0.03, 0.04, 0.05, 0.06)


def last_loading(series: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The records of the last loading: after the last fall of the vertical strain."""
    e = series["vertical_strain"]
    falls = np.flatnonzero(np.diff(e) < 0)
    start = int(falls[-1]) + 1 if len(falls) else 0
    return {k: v[start:] for k, v in series.items()}


def read_series(folder: Path) -> dict[str, np.ndarray]:
    names = (folder / "series.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(folder / "series.csv", delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, k] for k, n in enumerate(names)}


def table(series: dict[str, np.ndarray], strains=STRAINS) -> list[tuple[float, float | None, float | None]]:
    """(strain, stress in Pa, damage) at each strain the last loading reached (None past its end)."""
    s = last_loading(series)
    e = s["vertical_strain"]
    rows = []
    for x in strains:
        if len(e) == 0 or x > e.max():
            rows.append((x, None, None))
        else:
            rows.append((x, float(np.interp(x, e, s["vertical_stress"])), float(np.interp(x, e, s["damage"]))))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", help="run folders, each optionally FOLDER=LABEL")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ad) = plt.subplots(1, 2, figsize=(10, 4))
    print("| run | " + " | ".join(f"{x:.0%}" for x in STRAINS) + " |")
    for item in args.folders:
        folder, _, label = item.partition("=")
        s = read_series(Path(folder))
        last = last_loading(s)
        label = label or Path(folder).name
        ax.plot(100 * last["vertical_strain"], last["vertical_stress"] / 1e6, label=label)
        ad.plot(100 * last["vertical_strain"], last["damage"], label=label)
        cells = [("-" if p is None else f"{p / 1e6:.1f} MPa, {d:.1e}") for _, p, d in table(s)]
        print(f"| {label} | " + " | ".join(cells) + " |")
    ax.set_xlabel("vertical strain (%)"), ax.set_ylabel("vertical stress (MPa)")
    ad.set_xlabel("vertical strain (%)"), ad.set_ylabel("damage (broken bonds / bonds)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print("wrote", args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
