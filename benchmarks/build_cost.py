"""What building a large model costs before its first step: the bonded packing of
throughput.py (common.bonded_packing) built with ModelBuilder.add_bodies, then finalized (the
vectorised Model._build and the initial contact detection, on the device), at each N, with the
grid it got and the process's peak memory.

    python benchmarks/build_cost.py --device cpu --n 100000 1000000

Prints one line per N; appends records (benchmark "build_cost") to
benchmarks/results/build_cost.json unless --no-save.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import base_record, save_records  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--n", type=int, nargs="+", default=[100000])
    ap.add_argument("--no-save", action="store_true")
    a = ap.parse_args(argv)
    from throughput import BONDED_LAW, build_case

    from gouge_warp.device import device_description, resolve_device
    from gouge_warp.laws import ContactLaw

    device = resolve_device(a.device)
    records = []
    for n in a.n:
        t0 = time.perf_counter()
        builder = build_case("bonded", n, False)
        t1 = time.perf_counter()
        model = builder.finalize(ContactLaw(**BONDED_LAW), device=device)
        t2 = time.perf_counter()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # (kB on Linux) -> GB
        rec = base_record("build_cost", device_description(device)) | dict(
            n_subgrains=n, build_s=t1 - t0, finalize_s=t2 - t1, n_nodes=model.n_nodes, n_bond_rows=model.n_bonds,
            n_cells=model.n_cells, cell_capacity=model.cell_capacity, peak_rss_gb=rss)
        records.append(rec)
        print(f"N={n}: build {rec['build_s']:.1f} s, finalize {rec['finalize_s']:.1f} s; {model.n_nodes} nodes, "
              f"{model.n_bonds} bond rows, {model.n_cells} cells of {model.cell_capacity}; peak RSS {rss:.1f} GB "
              "(the process so far)", flush=True)
        del model, builder
    return save_records("build_cost", records, a.no_save)


if __name__ == "__main__":
    raise SystemExit(main())
