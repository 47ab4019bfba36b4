"""Time of each stage of a step (broadphase check, narrowphase, contact law, integration) on
the packing of throughput.py, from the stage modules' own recorded launches.

    python benchmarks/stage_times.py --n 4000 16000 [--repeats 200] [--device cpu]

After 1000 steps (the packing pressed into contact) each stage's launches are replayed
``repeats`` times on the same state (the broadphase line is its skin check, not a rebuild).
For A/B comparisons of two trees run them alternately on the same machine (PYTHONPATH to the
other tree's package, as benchmarks/compare_paths.py lays it out).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import hexagon_packing  # noqa: E402
from throughput import R  # noqa: E402

import warp as wp  # noqa: E402

from gouge_warp.kernels import broadphase, contact_law, integrate, narrowphase  # noqa: E402
from gouge_warp.laws import ContactLaw  # noqa: E402
from gouge_warp.model import ModelBuilder  # noqa: E402
from gouge_warp.simulator import Simulator  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[4000])
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    for n in args.n:
        builder, _ = hexagon_packing(ModelBuilder, n, R, seed=1, periodic=False, wall_speed=2.0)
        model = builder.finalize(ContactLaw(k_n=1e15, k_t=1e15, mu_p=0.5, gamma=0.3), device=args.device)
        sim = Simulator(model, dt_safety=0.5, check_interval=500)
        state, control = model.state(), model.control()
        sim.run(state, control, 1000)
        dt = sim._dt_array(sim.dt)  # the kernels read each world's step from a device array
        stages = {"broadphase": broadphase.launch(model, state, True), "narrowphase": narrowphase.launch(model, state, True),
                  "law": contact_law.launch(model, state, dt, True),
                  "integrate": integrate.launch(model, state, control, dt, True)}
        times = {}
        for name, cmds in stages.items():
            wp.synchronize_device(model.device)
            t0 = time.perf_counter()
            for _ in range(args.repeats):
                for cmd in cmds:
                    cmd.launch()
            wp.synchronize_device(model.device)
            times[name] = (time.perf_counter() - t0) / args.repeats
        total = sum(times.values())
        print(f"N={n}: " + ", ".join(f"{k} {v * 1e3:.3f} ms ({v / n * 1e9:.0f} ns/body)" for k, v in times.items())
              + f"; step {total * 1e3:.2f} ms, {n / total:.3e} body-steps/s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
