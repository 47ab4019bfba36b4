"""Energy of an undamped, frictionless packing against the time step: nine hexagons rattling in
a box for 1e5 steps, over many sample seeds (the stability tests use one).

    python benchmarks/energy_vs_dt.py --dt-safety 0.7 0.35 0.2 [--seeds 24] [--steps 100000]

For each dt_safety: the final E/E0 - 1 and the drift (mean of the last 8 of 40 samples over the
first 8) of every seed whose box starts without any overlap (random_packing's walls can cut a
jittered hexagon: such a start releases its spring energy, which is not the integrator's), and
their mean (a bias) and RMS (the spread). The law is conservative, so what this measures is the
integrator's error at impacts, which shrinks with dt. CPU, one process.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from scenes import random_packing  # noqa: E402
from test_stability import A, KN, energy_drift, energy_record  # noqa: E402

from gouge_warp.detection import check_initial_overlaps  # noqa: E402
from gouge_warp.laws import ContactLaw  # noqa: E402
from gouge_warp.simulator import Simulator  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dt-safety", type=float, nargs="+", default=[0.7, 0.35, 0.2])
    ap.add_argument("--seeds", type=int, default=24, help="seeds tried (those with an initial overlap are skipped)")
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    law = ContactLaw(k_n=KN, k_t=KN, gamma=0.0, mu_p=0.0)
    boxes = []
    for seed in range(args.seeds):
        builder = random_packing(3, A, seed=seed, speed=2.0, box=True)
        model = builder.finalize(law, device=args.device)
        if not check_initial_overlaps(model, tolerance=0.0):
            boxes.append((seed, builder))
    print(f"{len(boxes)} of {args.seeds} seeds start without overlap: {[s for s, _ in boxes]}")
    print("| dt_safety | final E/E0 - 1: mean | RMS | max abs | drift: mean | RMS |")
    print("| --- | --- | --- | --- | --- | --- |")
    for dts in args.dt_safety:
        final, drift = [], []
        for _, builder in boxes:
            model = builder.finalize(law, device=args.device)
            sim = Simulator(model, dt_safety=dts, check_interval=1000)
            state, control = model.state(), model.control()
            record = energy_record(model, sim, state, control, args.steps, 40)
            final.append(record[-1] - 1.0)
            drift.append(energy_drift(record))
        f, d = np.array(final), np.array(drift)
        print(f"| {dts:g} | {f.mean():+.4f} | {np.sqrt((f**2).mean()):.4f} | {np.abs(f).max():.4f} "
              f"| {d.mean():+.4f} | {np.sqrt((d**2).mean()):.4f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
