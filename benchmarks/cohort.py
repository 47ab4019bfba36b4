"""Cohort wall time, batched (one Model, one launch per stage for every world) against one by
one, on one device; and how far the batched members are from their single runs.

    python benchmarks/cohort.py --scene brazilian --preset tiny --n-worlds 20 --device cuda
    python benchmarks/cohort.py --scene brazilian --preset tiny --n-worlds 4 --device cpu --set max_steps=3000

Both ways run the same members (sample seeds 0 .. n-1) into run folders under --work, with every
product on but VTK; the wall times include building each member (sample, tessellation, model)
and writing its products, i.e. what a user waits for (batched_speedup); the time spent building
(sample, model, start: the same work both ways, on the CPU) is also taken out
(stepping_speedup). The record goes to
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
    from gouge_warp.scenarios.batch_run import BatchRunner
    from gouge_warp.scenarios.runner import Runner

    # Where the time goes, both ways: building (sample, tessellation, model, start), stepping
    # (Simulator.run), the records (measure and row), appending them (series.csv and run.h5),
    # snapshots, checkpoints and plots; the outermost timed call of a stack counts alone, so the
    # parts add up without double counting. The rest (summaries, the batch's loop) is "other".
    from gouge_warp.io.hdf5 import RunFile
    from gouge_warp.scenarios.run_folder import SeriesWriter
    from gouge_warp.simulator import Simulator

    parts = dict.fromkeys(("build", "step", "record", "append", "snapshot", "checkpoint", "plots"), 0.0)
    depth = [0]
    chunks = [0]  # Simulator.run calls outside building: the chunks, each ended by a status read

    def timed(fn, part):
        def wrapper(*a, **k):
            depth[0] += 1
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                depth[0] -= 1
                if depth[0] == 0:
                    parts[part] += time.perf_counter() - t0
                    chunks[0] += part == "step"
        return wrapper

    Runner.build = timed(Runner.build, "build")  # (a batch builds its members with it, then assembles them)
    BatchRunner._assemble = timed(BatchRunner._assemble, "build")
    Simulator.run = timed(Simulator.run, "step")
    Runner._record = timed(Runner._record, "record")
    RunFile.append_series = timed(RunFile.append_series, "append")
    SeriesWriter.append = timed(SeriesWriter.append, "append")
    Runner._snapshot = timed(Runner._snapshot, "snapshot")
    Runner._checkpoint = timed(Runner._checkpoint, "checkpoint")
    cls = scene_class(args.scene)
    cls.plots = timed(cls.plots, "plots")
    sets = dict(vtk=False, device=args.device, checkpoint_every_s=1e9) | parse_set(args.sets)

    def scene(seed):
        return cls(cls.configure(args.preset, None, sets | dict(seed=seed)))

    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="cohort_bench_"))
    seeds = list(range(args.n_worlds))
    shutil.rmtree(work / "batched", ignore_errors=True)
    shutil.rmtree(work / "single", ignore_errors=True)
    # compile every kernel variant first, so that neither way pays for it: the single scene's and
    # the batch's (the batched kernels are other modules; until 2026-12-22 only the single ones
    # were warmed, and the H100's batched "step" of 5.2 s held 3.8 s of their CUDA compilation)
    run_scene(scene(0), work / "warmup", progress=False)
    if args.n_worlds > 1:
        short = [cls(cls.configure(args.preset, None, sets | dict(seed=s, max_steps=50))) for s in seeds[:2]]
        run_batched(short, [work / "warmup_batch" / f"seed{s}" for s in seeds[:2]], progress=False)
    def taken(total):
        out = {k: round(v, 3) for k, v in parts.items()}
        out["other"] = round(total - sum(parts.values()), 3)
        out["chunks"] = chunks[0]
        for k in parts:
            parts[k] = 0.0
        chunks[0] = 0
        return out

    taken(0.0)
    t = time.perf_counter()
    res = run_batched([scene(s) for s in seeds], [work / "batched" / f"seed{s}" for s in seeds], progress=False)
    t_batched = time.perf_counter() - t
    batched_parts = taken(t_batched)
    build_batched = batched_parts["build"]
    failed = [s for s, r in zip(seeds, res) if isinstance(r, BaseException)]
    print(f"batched: {args.n_worlds} worlds in {t_batched:.1f} s" + (f"; failed: {failed}" if failed else ""))
    print(f"  parts (s): {batched_parts}")  # (in the log that comes back from a GPU machine)
    rec = base_record("cohort", device_description(resolve_device(args.device))) | dict(
        scene=args.scene, preset=args.preset, sets={k: str(v) for k, v in parse_set(args.sets).items()},
        n_worlds=args.n_worlds, batched_s=t_batched, batched_build_s=build_batched, batched_parts_s=batched_parts,
        failed=failed,
        steps=[r.get("steps") for r in res if isinstance(r, dict)])
    if not args.skip_single:
        t = time.perf_counter()
        for s in seeds:
            run_scene(scene(s), work / "single" / f"seed{s}", progress=False)
        t_single = time.perf_counter() - t
        single_parts = taken(t_single)
        build_single = single_parts["build"]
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
        # the stepping alone (with the records, snapshots and checkpoints between chunks)
        step_b, step_s = t_batched - build_batched, t_single - build_single
        rec |= dict(single_s=t_single, single_build_s=build_single, single_parts_s=single_parts, batched_speedup=t_single / t_batched,
                    stepping_speedup=step_s / step_b, max_relative_series_difference=max(diffs) if diffs else None)
        print(f"one by one: {t_single:.1f} s ({build_single:.1f} s building); batched: {t_batched:.1f} s "
              f"({build_batched:.1f} s building); speed-up {t_single / t_batched:.2f} in all, "
              f"{step_s / step_b:.2f} stepping; largest relative difference of a member's series from its single "
              f"run: {rec['max_relative_series_difference']:.3g}")
        print(f"{'part (s)':12s} {'one by one':>11s} {'batched':>9s}")
        for k in single_parts:
            print(f"{k:12s} {single_parts[k]:11.2f} {batched_parts[k]:9.2f}" if k != "chunks" else
                  f"{k:12s} {single_parts[k]:11d} {batched_parts[k]:9d}")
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
