"""How often a loaded contact sits on a concave corner's vertex (the narrowphase's vertex
candidate, docs/model.md "Concave corners"): a run folder's newest checkpoint stepped on the CPU,
its loaded contacts counted every EVERY steps.

    python benchmarks/concave_contacts.py RUN_DIR [STEPS] [EVERY]

A vertex candidate's normal is V - P, not its segment's normal: that is how it is told apart.
The run is stepped without its scene's controls or records, so keep STEPS short (a loading
wall goes on moving; the oedometer's final state past its last strain trips the overlap guard).
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import restored_scene  # noqa: E402


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    run = Path(argv[0])
    steps = int(argv[1]) if len(argv) > 1 else 2000
    every = int(argv[2]) if len(argv) > 2 else 100
    scene = restored_scene(run, "cpu")
    start = scene.steps
    scene.sim.check_interval = 500
    m, st, c = scene.model, scene.state, scene.state.contacts
    samples = loaded = vertex = on_wall = 0
    for _ in range(steps // every):
        scene.sim.run(st, scene.control, every)
        part, gap = c.candidate_partner.numpy(), c.candidate_gap.numpy()
        seg, nrm, off = c.candidate_segment.numpy(), c.candidate_normal.numpy(), st.node_offset.numpy()
        on = np.flatnonzero((part >= 0) & (gap < 0))
        e = off[m.node_next_np[seg[on]]] - off[seg[on]]
        n_seg = np.stack([e[:, 1], -e[:, 0]], 1) / np.linalg.norm(e, axis=1)[:, None]
        v = np.abs((n_seg * nrm[on]).sum(1) - 1.0) > 1e-9
        samples += 1
        loaded += len(on)
        vertex += int(v.sum())
        on_wall += int((m.body_kinematic_np[part[on[v]]] != 0).sum())
    print(f"{run} from step {start}: {samples} samples every {every} steps: {loaded / samples:.0f} loaded "
          f"contacts a sample, {vertex / samples:.2f} on a concave corner's vertex ({on_wall / samples:.2f} on a "
          f"wall's or block's)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
