"""Time of each stage of a step (broadphase check, narrowphase, contact law, integration) on
the packing of throughput.py (hexagons, or ``--scene bonded``, its loaded bonded packing) or the
Brazilian disc, from the stage modules' own recorded launches.

    python benchmarks/stage_times.py --n 4000 16000 [--repeats 200] [--device cpu]
    python benchmarks/stage_times.py --scene brazilian [--preset quick]
    python benchmarks/stage_times.py --run docs/results/shear-reference-h100 --steps 200
    python benchmarks/stage_times.py --scene brazilian --preset tiny --n-worlds 1 20 --steps 2000
    python benchmarks/stage_times.py --scene bonded --n 1000000 --steps 3000 --law-bound

After ``--steps`` steps (1000: the packing pressed into contact) each stage's launches are
replayed ``repeats`` times on the same state (``--run DIR``: a run folder's scene from its
newest checkpoint, stepped ``--steps`` further) (the broadphase line is its skin check, not a
rebuild). For A/B comparisons of two trees run them alternately on the same machine
(PYTHONPATH to the other tree's package, as benchmarks/compare_paths.py lays it out); on a
noisy machine, count instructions instead (benchmarks/stage_instructions.py).

``--law-bound`` also replays the law with its force atomics compiled out (its forces are then
wrong; it is timed, never stepped): the law's time less that is what the atomics cost, the
most that #14's per-body gather could save (a gather still reads and adds every pair force).

``--n-worlds K ...`` (with --scene brazilian): K discs (sample seeds 0 .. K-1) as the worlds of
one batched Model, as a cohort steps them (scenarios/batch_run.py), none of them waiting; K = 1
is the single scene with its own kernels. For each K the line also gives the step as a run takes
it, ``--steps`` steps replayed from the captured graphs (``graph``), which is what the cohort
benchmark's "step" part pays (on an H100 the cohort's batched step came to about 91 us for 20
tiny discs, once the compilation its timing held is taken out, against 65 us for one disc
alone: an estimate, benchmarks/RESULTS.md; this measures it, stage by stage).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import stage_commands, stage_scene  # noqa: E402

import warp as wp  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", choices=("packing", "bonded", "brazilian"), default="packing")
    ap.add_argument("--preset", default=None, help="with --scene brazilian (default: the main job's disc)")
    ap.add_argument("--n", type=int, nargs="+", default=[4000], help="bodies of the packing")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--run", default=None, help="a run folder: time its scene at its newest checkpoint")
    ap.add_argument("--cell-capacity", type=int, default=None, help="the packing's segments per grid cell "
                    "(default: the model's own choice)")
    ap.add_argument("--law-bound", action="store_true",
                    help="also time the law with its atomics compiled out (not counted in the step): "
                         "the bound on #14's per-body gather")
    ap.add_argument("--n-worlds", type=int, nargs="+", default=None,
                    help="with --scene brazilian: time K discs batched as one Model, for each K given")
    args = ap.parse_args()
    if args.n_worlds is not None:
        if args.scene != "brazilian" or args.run is not None:
            ap.error("--n-worlds needs --scene brazilian (and no --run)")
        if min(args.n_worlds) < 1:
            ap.error(f"--n-worlds must be >= 1, got {args.n_worlds}")
        for k in args.n_worlds:
            model, sim, state, control = batched_discs(k, args.preset, args.device)
            report(f"brazilian x {k}", model, sim, state, control, args, graph=True)
        return 0
    label = args.scene if args.run is None else Path(args.run).name
    for n in args.n if args.scene in ("packing", "bonded") and args.run is None else [None]:
        model, sim, state, control = stage_scene(args.scene, n, args.preset, args.device, args.cell_capacity,
                                                 args.run)
        report(label, model, sim, state, control, args, n)
    return 0


def batched_discs(k: int, preset: str | None, device: str):
    """(model, sim, state, control) of k Brazilian discs (seeds 0 .. k-1) batched as a cohort
    builds them; k = 1: the single scene (its own, unbatched kernels)."""
    if k == 1:
        return stage_scene("brazilian", None, preset, device)
    from gouge_warp.scenarios.batch_run import BatchRunner
    from gouge_warp.scenarios.brazilian import BrazilianScene

    scenes = [BrazilianScene(BrazilianScene.configure(preset, None, {"device": device, "vtk": False, "seed": s}))
              for s in range(k)]
    batch = BatchRunner(scenes, progress=False)
    batch.build()  # (no world waits until a cohort's loop sets step_until: tests/test_batch.py)
    return batch.model, batch.sim, batch.state, batch.control


def report(label: str, model, sim, state, control, args, n: int | None = None, graph: bool = False) -> None:
    """Step ``args.steps``, then print each stage's time (its recorded launches replayed
    ``args.repeats`` times) and, with ``graph``, the step replayed from the captured graphs."""
    n = model.n_bodies if n is None else n
    sim.run(state, control, args.steps)
    times = {}
    for name, cmds in stage_commands(model, sim, state, control, args.law_bound).items():
        wp.synchronize_device(model.device)
        t0 = time.perf_counter()
        for _ in range(args.repeats):
            for cmd in cmds:
                cmd.launch()
        wp.synchronize_device(model.device)
        times[name] = (time.perf_counter() - t0) / args.repeats
    bound = times.pop("law without atomics", None)
    total = sum(times.values())
    line = (f"{label} N={n}: " + ", ".join(f"{k} {v * 1e3:.3f} ms ({v / n * 1e9:.0f} ns/body)"
                                          for k, v in times.items())
            + f"; step {total * 1e3:.2f} ms, {n / total:.3e} body-steps/s")
    if bound is not None:
        line += (f"; law without atomics {bound * 1e3:.3f} ms (the atomics {(times['law'] - bound) * 1e6:.1f} us, "
                 f"{(times['law'] - bound) / total:.1%} of the step)")
    if graph:
        wp.synchronize_device(model.device)
        t0 = time.perf_counter()
        sim.run(state, control, args.steps)  # (status read every check_interval steps, as in a run)
        wp.synchronize_device(model.device)
        per = (time.perf_counter() - t0) / args.steps
        line += f"; graph {per * 1e6:.1f} us a step ({model.n_nodes} nodes)"
    print(line, flush=True)


if __name__ == "__main__":
    raise SystemExit(main())
