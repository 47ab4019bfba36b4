"""Whether a loading-rate bias depends on the subgrain size: the same discs (subgrain size and
seed) at two platen velocities, each disc compared with itself.

    python docs/paired_rate_check.py SLOW_TABLE FAST_TABLE [--value diametral_strength_pa] [--out X.csv]

Each TABLE is a sweep's summary.csv (or its folder). Rows are paired on (subgrain_size, seed);
for each size the table gives the pairs, the mean relative difference fast/slow - 1 with its
standard error over the pairs, and the range. Pairing takes the sample-to-sample scatter (10 %
here) out of the comparison, which is what lets four seeds resolve a bias of a per cent.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

from gouge_warp.scenarios.sweep_merge import read_rows


def _rows(path: Path) -> list[dict]:
    """The finished rows of a sweep's summary.csv (or its folder)."""
    return [r for r in read_rows(path) if r.get("status") == "ok"]


def paired(slow: list[dict], fast: list[dict], value: str) -> list[dict]:
    """Per subgrain size: n pairs, mean and standard error of fast/slow - 1, min, max, and the
    two velocities (m/s)."""
    fast_by = {(float(r["subgrain_size"]), int(r["seed"])): r for r in fast}
    by_size: dict[float, list[tuple[float, dict, dict]]] = {}
    for r in slow:
        key = (float(r["subgrain_size"]), int(r["seed"]))
        if key in fast_by:
            f = fast_by[key]
            by_size.setdefault(key[0], []).append((float(f[value]) / float(r[value]) - 1.0, r, f))
    out = []
    for d in sorted(by_size, reverse=True):
        rel = [x[0] for x in by_size[d]]
        n = len(rel)
        mean = sum(rel) / n
        sem = math.sqrt(sum((x - mean) ** 2 for x in rel) / (n - 1) / n) if n > 1 else float("nan")
        slow_v = {float(x[1]["platen_velocity"]) for x in by_size[d]}
        fast_v = {float(x[2]["platen_velocity"]) for x in by_size[d]}
        out.append(dict(subgrain_size=d, n=n, mean_rel=mean, sem_rel=sem, min_rel=min(rel), max_rel=max(rel),
                        seeds=sorted(int(x[1]["seed"]) for x in by_size[d]),
                        slow_velocity=sorted(slow_v), fast_velocity=sorted(fast_v)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("slow", type=Path)
    ap.add_argument("fast", type=Path)
    ap.add_argument("--value", default="diametral_strength_pa")
    ap.add_argument("--out", type=Path, default=None, help="also write the table as CSV")
    args = ap.parse_args(argv)
    table = paired(_rows(args.slow), _rows(args.fast), args.value)
    print(f"| d (um) | pairs | {args.value}: fast / slow - 1, mean +- standard error | lowest / highest |")
    print("| --- | --- | --- | --- |")
    for t in table:
        print(f"| {t['subgrain_size'] * 1e6:g} | {t['n']} | {100 * t['mean_rel']:+.2f} % +- {100 * t['sem_rel']:.2f} % "
              f"| {100 * t['min_rel']:+.2f} % / {100 * t['max_rel']:+.2f} % |")
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, list(table[0]))
            w.writeheader()
            w.writerows(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
