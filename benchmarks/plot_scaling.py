"""The scaling plot of #14: subgrain-steps per second against N, CPU and GPU, log-log, from the
records of benchmarks/results/throughput.json (throughput.py), with LAMMPS where it ran beside.

    python benchmarks/plot_scaling.py [--out benchmarks/results/throughput_scaling.png]

One line per device, case and precision: the newest record at each N, labelled with the
commits they came from (so a line may join two codes; the label says which, and
benchmarks/RESULTS.md says what changed between them). The right panel is the
cost per subgrain-step (ns): flat where the cost per step is linear in N.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def series(records: list[dict]) -> dict:
    """{(device, case, precision, commits): {n: subgrain-steps/s}} of the unperiodic records: per
    device, case and precision the newest record at each n, and the commits those came from."""
    best: dict = {}
    for r in records:
        if r.get("benchmark") != "throughput" or r.get("periodic"):
            continue
        key = (r["device"], r.get("case", "hexagons"), r["precision"], int(r["n_subgrains"]))
        if key not in best or r["date"] >= best[key]["date"]:
            best[key] = r
    lines: dict = defaultdict(dict)
    commits: dict = defaultdict(list)
    for (device, case, precision, n), r in sorted(best.items()):
        lines[(device, case, precision)][n] = float(r["subgrain_steps_per_s"])
        if r["commit"] not in commits[(device, case, precision)]:
            commits[(device, case, precision)].append(r["commit"])
    return {key + (", ".join(commits[key]),): pts for key, pts in lines.items()}


def lammps_series(records: list[dict]) -> dict:
    """{n: LAMMPS body-steps/s}, the newest run at each n."""
    out, dates = {}, {}
    for r in records:
        if r.get("benchmark") == "throughput_vs_lammps" and r.get("lammps_body_steps_per_s"):
            n = int(r["n_subgrains"])
            if n not in out or r["date"] >= dates[n]:
                out[n], dates[n] = float(r["lammps_body_steps_per_s"]), r["date"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", default=str(RESULTS / "throughput.json"))
    ap.add_argument("--out", default=str(RESULTS / "throughput_scaling.png"))
    a = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = json.loads(Path(a.records).read_text())
    lines = series(records)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 6))
    for (device, case, precision, commit), pts in sorted(lines.items()):
        ns = sorted(pts)
        rate = [pts[n] for n in ns]
        gpu = device.startswith("cuda")
        style = dict(marker="o" if case == "hexagons" else "s", ls="-" if gpu else "--")
        machine = device[device.find("(") + 1:device.rfind(")")] if "(" in device else device
        label = f"{'GPU' if gpu else 'CPU'} {machine}, {case}, {precision}, {commit}"
        ax.loglog(ns, rate, label=label, **style)
        ax2.semilogx(ns, [1e9 / r for r in rate], **style)
        print(label + ": " + ", ".join(f"N={n}: {pts[n]:.3g}" for n in ns))
    lmp = lammps_series(records)
    if lmp:
        ns = sorted(lmp)
        ax.loglog(ns, [lmp[n] for n in ns], "k:^", label="LAMMPS body/rounded/polygon, CPU, one core (newest run per N)")
        ax2.semilogx(ns, [1e9 / lmp[n] for n in ns], "k:^")
    ax.axhline(5e8, color="grey", lw=0.8)
    ax.text(1e3, 5.6e8, "#14 goal: 5e8 at N = 1e6", fontsize=8, color="grey")
    ax.set_xlabel("subgrains N")
    ax.set_ylabel("subgrain-steps per second")
    ax.grid(True, which="both", alpha=0.3)
    ax.set_ylim(top=2e9)
    ax2.set_xlabel("subgrains N")
    ax2.set_ylabel("ns per subgrain-step (flat: cost linear in N)")
    ax2.set_yscale("log")
    ax2.grid(True, which="both", alpha=0.3)
    fig.suptitle("Throughput (benchmarks/throughput.py; the newest record at each N, its commits in the legend)",
                 fontsize=10)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=7, loc="lower center", ncol=2)
    fig.tight_layout(rect=(0, 0.17, 1, 1))
    fig.savefig(a.out, dpi=120)
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
