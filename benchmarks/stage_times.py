"""Time of each stage of a step (broadphase check, narrowphase, contact law, integration) on
the packing of throughput.py or the Brazilian disc, from the stage modules' own recorded launches.

    python benchmarks/stage_times.py --n 4000 16000 [--repeats 200] [--device cpu]
    python benchmarks/stage_times.py --scene brazilian [--preset quick]
    python benchmarks/stage_times.py --run docs/results/shear-reference-gpu-partial --steps 200

After ``--steps`` steps (1000: the packing pressed into contact) each stage's launches are
replayed ``repeats`` times on the same state (``--run DIR``: a run folder's scene from its
newest checkpoint, stepped ``--steps`` further) (the broadphase line is its skin check, not a
rebuild). For A/B comparisons of two trees run them alternately on the same machine
(PYTHONPATH to the other tree's package, as benchmarks/compare_paths.py lays it out); on a
noisy machine, count instructions instead (benchmarks/stage_instructions.py).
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
    ap.add_argument("--scene", choices=("packing", "brazilian"), default="packing")
    ap.add_argument("--preset", default=None, help="with --scene brazilian (default: the main job's disc)")
    ap.add_argument("--n", type=int, nargs="+", default=[4000], help="bodies of the packing")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--run", default=None, help="a run folder: time its scene at its newest checkpoint")
    ap.add_argument("--cell-capacity", type=int, default=None, help="the packing's segments per grid cell "
                    "(default: the model's own choice)")
    args = ap.parse_args()
    label = args.scene if args.run is None else Path(args.run).name
    for n in args.n if args.scene == "packing" and args.run is None else [None]:
        model, sim, state, control = stage_scene(args.scene, n, args.preset, args.device, args.cell_capacity,
                                                 args.run)
        n = model.n_bodies if n is None else n
        sim.run(state, control, args.steps)
        times = {}
        for name, cmds in stage_commands(model, sim, state, control).items():
            wp.synchronize_device(model.device)
            t0 = time.perf_counter()
            for _ in range(args.repeats):
                for cmd in cmds:
                    cmd.launch()
            wp.synchronize_device(model.device)
            times[name] = (time.perf_counter() - t0) / args.repeats
        total = sum(times.values())
        print(f"{label} N={n}: " + ", ".join(f"{k} {v * 1e3:.3f} ms ({v / n * 1e9:.0f} ns/body)"
                                                   for k, v in times.items())
              + f"; step {total * 1e3:.2f} ms, {n / total:.3e} body-steps/s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
