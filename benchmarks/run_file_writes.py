"""What run.h5 costs a run's host: appending a row of series values, and writing a snapshot.

    python benchmarks/run_file_writes.py [--rows 2000] [--observables 15] [--bodies 400] [--snapshots 20]
    PYTHONPATH=/tmp/old python benchmarks/run_file_writes.py      # another tree (compare_paths.extract)

Series: ``--rows`` rows of ``--observables`` values through ``RunFile.append_series`` (buffered,
written every 100 rows, as a run does), timed with the final flush. Snapshots: ``--snapshots``
calls of ``RunFile.write_snapshot`` for a State-like object of ``--bodies`` bodies (poses,
velocities, damage, stress: the fields a run's snapshot holds). Prints ms per row and per
snapshot; nothing is saved (a CPU-side micro benchmark for A/B comparisons on one machine).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np


class _Array:
    def __init__(self, a):
        self._a = np.asarray(a)

    def numpy(self):
        return self._a

    @property
    def shape(self):
        return self._a.shape


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=2000)
    ap.add_argument("--observables", type=int, default=15)
    ap.add_argument("--bodies", type=int, default=400)
    ap.add_argument("--snapshots", type=int, default=20)
    args = ap.parse_args()

    from gouge_warp.io.hdf5 import RunFile

    work = Path(tempfile.mkdtemp(prefix="run_file_writes_"))
    rf = RunFile(work / "series.h5", {"benchmark": "run_file_writes"})
    names = [f"observable_{k}" for k in range(args.observables)]
    t = time.perf_counter()
    for i in range(args.rows):
        rf.append_series({n: (float(i), "m") for n in names}, step=10 * i, time=1e-9 * i)
    rf.flush()
    per_row = (time.perf_counter() - t) / args.rows
    rf.close()

    # a snapshot of n bodies: write_snapshot reads the model's tables and the state's arrays;
    # damage and stress are passed in, so only the file's writing is timed
    from gouge_warp.io import hdf5

    n = args.bodies
    rng = np.random.default_rng(0)
    model = SimpleNamespace(n_bodies=n, n_bonds=0, periodic=False, grid_origin=(0.0, 0.0), nx=10, ny=10,
                            cell_size=1e-5)
    state = SimpleNamespace(step_index=_Array([0]), sim_time=_Array([0.0]), body_q=_Array(rng.random((n, 3))),
                            body_qd=_Array(rng.random((n, 3))))
    stress = dict(tensor=rng.random((n, 2, 2)), mean=rng.random(n), shear=rng.random(n))
    real = hdf5.fields.subgrain_stress
    hdf5.fields.subgrain_stress = lambda model, state: stress
    hdf5.RunFile.write_model = lambda self, model: None  # (the model's tables: written once per run)
    try:
        rf = RunFile(work / "snapshots.h5", {"benchmark": "run_file_writes"})
        t = time.perf_counter()
        for k in range(args.snapshots):
            state.step_index = _Array([k * 100])
            rf.write_snapshot(model, state, time=k * 1e-7, damage=np.zeros(n))
        per_snapshot = (time.perf_counter() - t) / args.snapshots
        rf.close()
    finally:
        hdf5.fields.subgrain_stress = real
    print(f"series: {per_row * 1e3:.3f} ms a row of {args.observables} observables ({args.rows} rows)")
    print(f"snapshots: {per_snapshot * 1e3:.2f} ms a snapshot of {n} bodies ({args.snapshots} snapshots)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
