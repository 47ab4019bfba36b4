"""Does this machine regenerate a sample as the machine that wrote it did?

    python benchmarks/sample_agreement.py RUN_DIR/sample.npz [--json OUT.json]

Regenerates the sample from the file's own scene and geometry parameters on this machine and
prints how far its subgrains lie from the file's (the largest vertex distance, m; across the
seam of a periodic sample, the minimum image) and both
digests (scenarios/sample_file.py: SHA-256 of polygons, grains and bonds). Then builds the same
scene with ``sample_file`` = the file and prints that digest, which must be the file's: a run
started from the file has the file's bodies whatever this machine generates
(docs/output.md, "The same sample on another machine").
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("sample")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    ap.add_argument("--device", default="cpu", help="where the scene is built (a GPU-only Warp needs cuda)")
    ap.add_argument("--save-regenerated", default=None, help="also write this machine's sample to this .npz")
    args = ap.parse_args()
    from gouge_warp.geometry.sample import load_sample_npz
    from gouge_warp.scenarios import scene_class
    from gouge_warp.scenarios.runner import Runner, _library_versions
    from gouge_warp.scenarios.sample_file import sample_digest

    saved = load_sample_npz(args.sample)
    cls = scene_class(saved.info["preset"])
    params = {k: v for k, v in saved.info["parameters"].items() if k in {p.name for p in cls.params()}}
    regenerated = cls(cls.configure(None, None, params | {"device": args.device, "vtk": False})).make_sample()
    same_shape = [len(a) for a in saved.polygons] == [len(b) for b in regenerated.polygons]
    period = (saved.domain["x1"] - saved.domain["x0"]) if saved.domain.get("periodic_x") else None

    def apart(a, b):
        d = a - b
        if period:  # (across the seam: a subgrain wrapped to the other side is the same subgrain)
            d[:, 0] -= period * np.round(d[:, 0] / period)
        return float(np.abs(d).max())

    distance = max(apart(a, b) for a, b in zip(saved.polygons, regenerated.polygons)) if same_shape else None
    if args.save_regenerated:
        from gouge_warp.geometry.sample import save_sample_npz

        save_sample_npz(regenerated, args.save_regenerated)
    scene = cls(cls.configure(None, None, params | {"device": args.device, "vtk": False,
                                                            "sample_file": args.sample}))
    Runner(scene, progress=False).build()
    out = dict(host=platform.node(), libraries=_library_versions(), file_digest=sample_digest(saved),
               regenerated_digest=sample_digest(regenerated), regenerated_max_distance_m=distance,
               same_topology=same_shape and np.array_equal(saved.bonds, regenerated.bonds),
               built_from_file_digest=sample_digest(scene.sample))
    for k, v in out.items():
        print(f"{k}: {v}")
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0 if out["built_from_file_digest"] == out["file_digest"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
