"""How closely a run resumed from a checkpoint follows the uninterrupted run, on one device.

On the CPU the answer is "bit for bit" (tests/test_scenes.py asserts it). On CUDA the contact
forces are summed with atomics in no fixed order, so two uninterrupted runs already differ by
round-off that grows through the dynamics; a resume can only be judged against that spread.
This script runs a small Brazilian disc three times: A and B uninterrupted, C interrupted after
``--cut`` records (a simulated crash just after a checkpoint) and resumed. It reports the largest
relative difference of the stress series and of the diametral strength for A-B and A-C.

    python benchmarks/restart_tolerance.py --device cuda

Writes a record to benchmarks/results/restart_tolerance.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import append_records, base_record  # noqa: E402

CASE = dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.006, record_strain=1e-4,
            snapshot_every=0, vtk=False)


def _series(run: Path) -> dict[str, np.ndarray]:
    names = (run / "series.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(run / "series.csv", delimiter=",", skiprows=1, ndmin=2)
    return {n: data[:, k] for k, n in enumerate(names)}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    n = min(len(a), len(b))
    scale = max(float(np.max(np.abs(a[:n]))), 1e-300)
    return float(np.max(np.abs(a[:n] - b[:n])) / scale)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="cpu")
    p.add_argument("--cut", type=int, default=25, help="records before the simulated crash")
    p.add_argument("--no-save", action="store_true")
    args = p.parse_args(argv)

    from gouge_warp.scenarios.runner import resume_run, run_scene
    from gouge_warp.scenarios.brazilian import BrazilianScene
    from gouge_warp.device import device_description, resolve_device

    cfg = CASE | {"device": args.device}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        summaries = {}
        for name in ("A", "B"):
            summaries[name] = run_scene(BrazilianScene(BrazilianScene.configure("quick", None, cfg)), tmp / name,
                                        progress=False)

        class Crash(BrazilianScene):
            calls = 0

            def measure(self):
                Crash.calls += 1
                if Crash.calls == args.cut + 1:
                    raise KeyboardInterrupt("simulated crash")
                return super().measure()

        try:
            run_scene(Crash(Crash.configure("quick", None, cfg | {"checkpoint_every_s": 1e-9})), tmp / "C", progress=False)
        except KeyboardInterrupt:
            pass
        resume_run(tmp / "C", progress=False)
        summaries["C"] = json.loads((tmp / "C" / "summary.json").read_text())
        s = {k: _series(tmp / k) for k in "ABC"}
    rows = len(s["A"]["sigma_eq"])
    out = dict(
        rows=rows, cut_record=args.cut,
        rows_equal=bool(len(s["A"]["sigma_eq"]) == len(s["B"]["sigma_eq"]) == len(s["C"]["sigma_eq"])),
        run_to_run_sigma_rel=_rel(s["A"]["sigma_eq"], s["B"]["sigma_eq"]),
        resume_sigma_rel=_rel(s["A"]["sigma_eq"], s["C"]["sigma_eq"]),
        run_to_run_strength_rel=abs(summaries["B"]["diametral_strength_pa"] / summaries["A"]["diametral_strength_pa"] - 1),
        resume_strength_rel=abs(summaries["C"]["diametral_strength_pa"] / summaries["A"]["diametral_strength_pa"] - 1),
        bit_identical_resume=bool(np.array_equal(np.column_stack(list(s["A"].values())),
                                                 np.column_stack(list(s["C"].values())), equal_nan=True)),
        strength_pa=summaries["A"]["diametral_strength_pa"],
    )
    rec = base_record("restart_tolerance", device_description(resolve_device(args.device))) | out
    print(json.dumps(rec, indent=1))
    if not args.no_save:
        print("wrote", append_records("restart_tolerance", [rec]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
