"""Cases per hour of a cohort sweep on 1 worker and on N workers of the same machine.

    python benchmarks/sweep_scaling.py --device cpu --workers 2 [--seeds 8] [--preset tiny]
    python benchmarks/sweep_scaling.py --device cuda --workers 4      # one worker per GPU

Runs the same Brazilian cohort (one disc per seed, `gouge-warp run brazilian --seeds`) into two
fresh folders, once with one Dask worker and once with N (one per core, or per GPU, each
pinned), and times each whole sweep, cluster start included. Scaling efficiency = (cases/hour
on N) / (N x cases/hour on 1). Appends a record to benchmarks/results/sweep_scaling.json
(`benchmark` "multi_gpu_sweep" with `n_gpus` when the workers are GPUs, else "sweep_scaling").
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import append_records, base_record  # noqa: E402

from gouge_warp.device import device_description, resolve_device  # noqa: E402
from gouge_warp.scenarios.sweep import run_cohort  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    from gouge_warp.config import parse_set

    base = dict(snapshot_every=0, vtk=False) | parse_set(args.sets)
    seeds = list(range(args.seeds))
    work = Path(tempfile.mkdtemp(prefix="sweep_scaling_"))
    rates = {}
    try:
        for n in sorted({1, args.workers}):
            out = work / f"w{n}"
            t0 = time.perf_counter()
            run_cohort("brazilian", seeds, out, base, preset=args.preset, device=args.device, quiet=True, workers=n)
            wall = time.perf_counter() - t0
            rates[n] = len(seeds) / wall * 3600.0
            print(f"{n} worker(s): {len(seeds)} cases in {wall:.1f} s, {rates[n]:.0f} cases/hour", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    n = args.workers
    eff = rates[n] / (n * rates[1])
    print(f"scaling efficiency on {n} workers: {eff:.2f}")
    dev = resolve_device(args.device)
    gpus = dev.startswith("cuda")
    rec = base_record("multi_gpu_sweep" if gpus else "sweep_scaling", device_description(dev)) | dict(
        n_workers=n, n_cases=len(seeds), preset=args.preset, cases_per_hour_1=rates[1], cases_per_hour_n=rates[n],
        scaling_efficiency=eff) | ({"n_gpus": n} if gpus else {})
    if not args.no_save:
        print("appended to", append_records("sweep_scaling", [rec]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
