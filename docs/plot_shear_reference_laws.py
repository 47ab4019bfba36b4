"""The reference gouge's friction, compaction and damage against shear displacement under the
three contact laws it has run with, one figure: the law it began with
(docs/results/shear-reference-partial: CPU, stopped at 1.52 mm), the inside-test law of 9d4b6f9
(docs/results/shear-reference-gpu-partial: an H100, its last 0.08 mm on the CPU) and the law of
2bde70f, whose concave corners (the teeth's roots) resist a node below them
(docs/results/shear-reference-h100: one H100 segment). Each run draws its own four plots.

    python docs/plot_shear_reference_laws.py      # writes docs/img/shear_reference_laws.png
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


ROOT = Path(__file__).resolve().parent
RUNS = {"law it began with (CPU)": ROOT / "results/shear-reference-partial",
        "inside-test law, 9d4b6f9 (H100 to 2.42 mm, then CPU)": ROOT / "results/shear-reference-gpu-partial",
        "concave-corner law, 2bde70f (H100)": ROOT / "results/shear-reference-h100"}
SHEAR = 3  # the shear phase's index in series.csv


def shear_rows(folder: Path) -> dict[str, np.ndarray]:
    d = np.genfromtxt(folder / "series.csv", delimiter=",", names=True)
    return {k: d[k][d["phase"] == SHEAR] for k in d.dtype.names} | {"all": d}


def main() -> None:
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), dpi=120, sharex=True)
    for label, folder in RUNS.items():
        d = shear_rows(folder)
        x = d["shear_displacement"] * 1e3
        axes[0].plot(x, d["friction"], lw=0.8, label=label)
        axes[1].plot(x, d["compaction"], lw=1.2, label=label)
        axes[2].plot(x, d["damage_relative"], lw=1.2, label=label)
    for ax, name in zip(axes, ("friction tau/sigma_N", "compaction", "damage since shear start")):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[2].set_xlabel("shear displacement (mm)")
    fig.suptitle("reference gouge (70 grains, 40 MPa, 1 m/s): three contact laws")
    fig.tight_layout()
    fig.savefig(ROOT / "img/shear_reference_laws.png")


if __name__ == "__main__":
    main()
