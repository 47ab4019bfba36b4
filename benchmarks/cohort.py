"""Cohort wall time, batched (one Model, one launch per stage for every world) against one by
one, on one device; and how far the batched members are from their single runs.

    python benchmarks/cohort.py --scene brazilian --preset tiny --n-worlds 20 --device cuda
    python benchmarks/cohort.py --scene brazilian --preset tiny --n-worlds 4 --device cpu --set max_steps=3000

Both ways run the same members (sample seeds 0 .. n-1) into run folders under --work, with every
product on but VTK; the wall times include building each member (sample, tessellation, model)
and writing its products, i.e. what a user waits for. The record goes to
benchmarks/results/cohort.json (benchmark "cohort", n_worlds, batched_speedup, the device).
On the CPU the members must be bit-identical (the script fails otherwise); on CUDA it reports
the largest relative difference of each member's series from its single run.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from common import append_records, base_record


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default="brazilian")
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--n-worlds", type=int, default=20)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--work", default=None, help="folder for the run folders (default: a temporary one, removed)")
    ap.add_argument("--skip-single", action="store_true", help="time the batched cohort only")
    ap.add_argument("--no-save", action="store_true")
    args = ap.parse_args()

    from gouge_warp.config import parse_set
    from gouge_warp.device import device_description, init_warp, resolve_device
    from gouge_warp.scenarios import scene_class
    from gouge_warp.scenarios.batch_run import run_batched
    from gouge_warp.scenarios.runner import run_scene

    init_warp()
    cls = scene_class(args.scene)
    sets = dict(vtk=False, device=args.device, checkpoint_every_s=1e9) | parse_set(args.sets)

    def scene(seed):
        return cls(cls.configure(args.preset, None, sets | dict(seed=seed)))

    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="cohort_bench_"))
    seeds = list(range(args.n_worlds))
    shutil.rmtree(work / "batched", ignore_errors=True)
    shutil.rmtree(work / "single", ignore_errors=True)
    # compile every kernel variant first, so that neither way pays for it
    run_scene(scene(0), work / "warmup", progress=False)
    t = time.perf_counter()
    res = run_batched([scene(s) for s in seeds], [work / "batched" / f"seed{s}" for s in seeds], progress=False)
    t_batched = time.perf_counter() - t
    failed = [s for s, r in zip(seeds, res) if isinstance(r, BaseException)]
    print(f"batched: {args.n_worlds} worlds in {t_batched:.1f} s" + (f"; failed: {failed}" if failed else ""))
    rec = base_record("cohort", device_description(resolve_device(args.device))) | dict(
        scene=args.scene, preset=args.preset, sets={k: str(v) for k, v in parse_set(args.sets).items()},
        n_worlds=args.n_worlds, batched_s=t_batched, failed=failed)
    if not args.skip_single:
        t = time.perf_counter()
        for s in seeds:
            run_scene(scene(s), work / "single" / f"seed{s}", progress=False)
        t_single = time.perf_counter() - t
        diffs = []
        for s in seeds:
            if s in failed:
                continue
            a = np.genfromtxt(work / "batched" / f"seed{s}" / "series.csv", delimiter=",", names=True)
            b = np.genfromtxt(work / "single" / f"seed{s}" / "series.csv", delimiter=",", names=True)
            if a.shape != b.shape:
                diffs.append(float("inf"))
                continue
            diffs.append(max(float(np.abs(a[c] - b[c]).max() / (np.abs(b[c]).max() + 1e-300)) for c in b.dtype.names))
        rec |= dict(single_s=t_single, batched_speedup=t_single / t_batched,
                    max_relative_series_difference=max(diffs) if diffs else None)
        print(f"one by one: {t_single:.1f} s; batched speed-up {t_single / t_batched:.2f}; largest relative "
              f"difference of a member's series from its single run: {rec['max_relative_series_difference']:.3g}")
        if resolve_device(args.device) == "cpu" and any(d != 0 for d in diffs):
            print("FAIL: on the CPU a batched member must equal its single run bit for bit")
            return 1
    if not args.no_save:
        print(f"record appended to {append_records('cohort', [rec])}")
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
