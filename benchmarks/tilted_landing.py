"""A square landing on a flat wall at a small tilt, undamped and frictionless: its kinetic
energy after the bounce against before, over tilt angles and time steps.

    python benchmarks/tilted_landing.py [--angles 0 1e-6 1e-4 1e-3 1e-2 0.1] [--dt-safety 0.7 0.2 0.05]
    PYTHONPATH=/tmp/old python benchmarks/tilted_landing.py      # another tree, laid out as installed

The case is the "face on wall" impact of tests/test_stability.py (a 20 um square at 100 m/s onto a
wall whose contour has nodes along its top), with the square turned by the angle first. A
conservative law with a convergent integrator gives an error that shrinks with dt_safety; an
error that stays the same as dt_safety falls is the law's own (a potential that jumps), not the
integrator's. It also counts the steps in which some node's contact with the other body moved to
another segment of it with a gap deeper by more than two relative displacements of one step (a
jump: see docs/model.md, "Jumps at a partner's corner"). CPU, one process, a few seconds a run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from scenes import kinetic_energy, make, rect  # noqa: E402
from test_stability import IMPACTS, A, _drop_onto  # noqa: E402

from gouge_warp.model import ModelBuilder  # noqa: E402


def landing(angle: float, dt_safety: float, duration_steps_at_07: int = 1200) -> tuple[float, int, float]:
    """Final KE/E0 - 1, the number of jump steps, and the largest jump (m)."""
    target = IMPACTS["face on wall"][0]
    b = ModelBuilder()
    b.add_body(_drop_onto(rect(0, 0, A, A, angle), 0.0, 0.0), velocity=(0.0, -100.0), name="projectile")
    b.add_wall(target, name="target")
    model, sim, state, control = make(b, "cpu", dt_safety=dt_safety, gamma=0.0, mu_p=0.0)
    e0 = kinetic_energy(model, state)
    c, slots = state.contacts, model.slots
    last: dict = {}  # (node, partner) -> (segment, gap) of last step's loaded contacts
    jumps, largest = 0, 0.0
    for _ in range(int(duration_steps_at_07 * 0.7 / dt_safety)):
        sim.run(state, control, 1)
        partner, seg, gap = c.slot_partner.numpy(), c.candidate_segment.numpy(), c.candidate_gap.numpy()
        qd = state.body_qd.numpy()
        now = {}
        for s in np.flatnonzero((partner >= 0) & (gap < 0)):
            now[(s // slots, int(partner[s]))] = (int(seg[s]), float(gap[s]))
        jumped = False
        for key, (sg, g) in now.items():
            if key in last and last[key][0] != sg:
                # a displacement bound: both bodies' speeds (translation and spin) times dt
                bound = 2.0 * sim.dt * (np.abs(qd[:, :2]).sum(axis=1).max() + np.abs(qd[:, 2]).max() * A)
                depth = last[key][1] - g
                if depth > bound:
                    jumped = True
                    largest = max(largest, depth)
        jumps += jumped
        last = now
    return kinetic_energy(model, state) / e0 - 1.0, jumps, largest


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--angles", type=float, nargs="+", default=[0.0, 1e-6, 1e-4, 1e-3, 1e-2, 0.1],
                    help="tilts of the square, rad")
    ap.add_argument("--dt-safety", type=float, nargs="+", default=[0.7, 0.2, 0.05])
    args = ap.parse_args()
    print("| tilt (rad) | " + " | ".join(f"KE/E0 - 1 at dt_safety {d:g} (jump steps, largest m)"
                                         for d in args.dt_safety) + " |")
    print("| --- |" + " --- |" * len(args.dt_safety))
    for angle in args.angles:
        cells = []
        for dts in args.dt_safety:
            err, jumps, largest = landing(angle, dts)
            cells.append(f"{err:+.4f} ({jumps}, {largest:.1e})")
        print(f"| {angle:g} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
