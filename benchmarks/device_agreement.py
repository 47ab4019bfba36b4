"""How far a run on one device is from the same run on another: the same scene, configuration and
commit, e.g. the quick Brazilian disc on the CPU and on CUDA.

    python benchmarks/device_agreement.py RUN_A RUN_B [--label quick-brazilian] [--allow-absent]

RUN_A and RUN_B are finished run folders (``gouge-warp run ... --device cpu --out RUN_A`` and the
same with ``--device cuda``). The script checks that they ran the same configuration (everything
but the device and the run's provenance) and reports:
- each numeric value of summary.json: both values and their relative difference;
- each column of series.csv: the largest difference over the records both have, relative to
  the column's largest magnitude, and the record where the two first differ by more than 1e-6
  of it (the point where the round-off of one device's atomic sums has grown into the dynamics).

On the CPU two runs are bit-identical; CUDA sums contact forces with float64 atomics in no fixed
order, so the two devices agree only to round-off at first, and a chaotic phase (bonds breaking
at the peak, grains rearranging) amplifies it.

It also compares the two runs' samples, the model tables of their run.h5 files (positions,
contour nodes, bond points): two machines may generate a scene's sample differently (another
numpy), and then the runs measure that, not the device. On 2026-12-22 the small shear preset
made on an H100 machine had its subgrains up to 5.2e-7 m from this machine's (their areas equal
to 1e-14), and the two runs parted from their first record. The script says so, and the record
holds the largest difference (`sample_max_difference_m`). Appends a record with ``benchmark``
"device_agreement" to benchmarks/results/device_agreement.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import append_records, base_record  # noqa: E402

# configuration keys that may differ between the two runs: the device and the run's provenance
PROVENANCE = {"device", "device_resolved", "device_description", "code_commit", "warp_version", "python", "host",
              "libraries", "max_wall_time_s", "checkpoint_every_s"}


def _series(run: Path) -> dict[str, np.ndarray]:
    names = (run / "series.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(run / "series.csv", delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, k] for k, n in enumerate(names)}


# the run file's model tables that place the sample in space (m); the rest are counts and indices
SAMPLE_TABLES = ("body_position0", "node_local", "bond_position0")


def sample_difference(a: Path, b: Path) -> float | None:
    """The largest difference (m) between the placing tables of two run folders' run.h5 files;
    inf when their shapes differ (another sample), None when either has no run file."""
    import h5py

    if not ((a / "run.h5").exists() and (b / "run.h5").exists()):
        return None
    worst = 0.0
    with h5py.File(a / "run.h5", "r") as fa, h5py.File(b / "run.h5", "r") as fb:
        for name in SAMPLE_TABLES:
            if name not in fa["model"] or name not in fb["model"]:
                continue
            x, y = fa["model"][name][()], fb["model"][name][()]
            if x.shape != y.shape:
                return float("inf")
            if x.size:
                worst = max(worst, float(np.abs(x - y).max()))
    return worst


def config_differences(ca: dict, cb: dict, allow_absent: bool = False) -> tuple[list[str], list[str]]:
    """The configuration keys whose values differ (provenance aside), and those that only one of
    the two configurations has. With ``allow_absent`` a key that one side lacks is not a
    difference (a run older than the parameter: its config.json was written before it existed,
    and the code that resumed it used the parameter's default), nor is it inside a dict value
    (the units table)."""
    absent = sorted((set(ca) ^ set(cb)) - PROVENANCE)
    differ = []
    for k in sorted((set(ca) | set(cb)) - PROVENANCE):
        x, y = ca.get(k), cb.get(k)
        if allow_absent and (k not in ca or k not in cb):
            continue
        if allow_absent and isinstance(x, dict) and isinstance(y, dict):
            x, y = ({n: v for n, v in d.items() if n in x and n in y} for d in (x, y))
        if x != y:
            differ.append(k)
    return differ, absent


def compare(a: Path, b: Path, allow_absent: bool = False) -> dict:
    """The differences between run folders a and b (see the module docstring)."""
    for run in (a, b):
        if not (run / "summary.json").exists():
            raise ValueError(f"{run} has no summary.json: compare finished runs only")
    ca, cb = (json.loads((r / "config.json").read_text()) for r in (a, b))
    differ, absent = config_differences(ca, cb, allow_absent)
    if differ:
        raise ValueError(f"the runs differ in configuration, not only in device: {', '.join(differ)}"
                         + (" (--allow-absent passes the keys one side lacks)" if set(differ) & set(absent) else ""))
    sa, sb = (json.loads((r / "summary.json").read_text()) for r in (a, b))
    summary = {}
    for key in sorted(set(sa) & set(sb)):
        x, y = sa[key], sb[key]
        if isinstance(x, bool) or isinstance(y, bool) or not isinstance(x, (int, float)) \
                or not isinstance(y, (int, float)) or key in ("wall_time_s",):
            continue
        scale = max(abs(x), abs(y))
        summary[key] = dict(a=x, b=y, relative=abs(x - y) / scale if scale > 0 else 0.0)
    ra, rb = _series(a), _series(b)
    n = min(len(next(iter(ra.values()))), len(next(iter(rb.values()))))
    columns = {}
    for name in ra:
        if name not in rb:
            continue
        x, y = ra[name][:n], rb[name][:n]
        both_nan = np.isnan(x) & np.isnan(y)
        d = np.where(both_nan, 0.0, np.abs(x - y))
        finite = np.isfinite(x) | np.isfinite(y)
        scale = float(np.nanmax(np.abs(np.where(finite, np.nan_to_num(x), 0.0)))) if finite.any() else 0.0
        rel = np.nan_to_num(d / scale, nan=1.0) if scale > 0 else np.where(d > 0, 1.0, 0.0)
        over = np.nonzero(rel > 1e-6)[0]
        columns[name] = {"max_relative": float(rel.max()) if n else 0.0,
                         "first_record_over_1e-6": int(over[0]) if len(over) else None}
    return dict(run_a=str(a), run_b=str(b), sample_max_difference_m=sample_difference(a, b), absent_keys=absent,
                device_a=ca.get("device_description"), device_b=cb.get("device_description"),
                commit_a=ca.get("code_commit"), commit_b=cb.get("code_commit"), records_a=len(next(iter(ra.values()))),
                records_b=len(next(iter(rb.values()))), records_compared=n, summary=summary, series=columns)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_a", type=Path)
    ap.add_argument("run_b", type=Path)
    ap.add_argument("--label", default=None, help="a name for the case in the record")
    ap.add_argument("--allow-absent", action="store_true",
                    help="pass configuration keys that only one run has (an older run, made before the "
                         "parameter existed); they are listed")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    out = compare(args.run_a, args.run_b, args.allow_absent)
    print(f"{out['device_a']} vs {out['device_b']} (commits {out['commit_a']}, {out['commit_b']}); "
          f"{out['records_compared']} records compared ({out['records_a']} and {out['records_b']})")
    if out["absent_keys"]:
        print(f"configuration keys only one run has (passed): {', '.join(out['absent_keys'])}")
    gap = out["sample_max_difference_m"]
    if gap is None:
        print("samples: not compared (a run folder without run.h5)")
    elif gap > 0:
        print(f"samples DIFFER: positions up to {gap:.3g} m apart. The runs start from different samples "
              "(made on two machines?), so what follows measures the sample, not the device: run both "
              "from one sample (resume the same checkpoint on each device)")
    else:
        print("samples: identical (positions, contour nodes and bond points to the last bit)")
    print(f"{'summary value':34s} {'A':>14s} {'B':>14s} {'relative':>10s}")
    for k, v in out["summary"].items():
        print(f"{k:34s} {v['a']:14.7g} {v['b']:14.7g} {v['relative']:10.2e}")
    print(f"{'series column':34s} {'max relative':>14s} {'first record > 1e-6':>20s}")
    for k, v in out["series"].items():
        first = "-" if v["first_record_over_1e-6"] is None else str(v["first_record_over_1e-6"])
        print(f"{k:34s} {v['max_relative']:14.2e} {first:>20s}")
    if not args.no_save:
        rec = base_record("device_agreement", f"{out['device_a']} vs {out['device_b']}") | dict(label=args.label) | out
        print("record:", append_records("device_agreement", [rec]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
