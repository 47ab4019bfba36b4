"""A square's corner landing beside a tooth root (the wall's concave corner), undamped and
frictionless: its kinetic energy after the bounce against before, and the deepest vertex of the
square inside the wall with no contact, over offsets, tilts and time steps.

    python benchmarks/tooth_root_landing.py [--offsets -0.00001 -0.001] [--tilts 0 -0.05] [--dt-safety 0.7 0.2 0.05]
    (negative numbers in decimal notation: argparse takes "-1e-5" for an option)
    PYTHONPATH=/tmp/old python benchmarks/tooth_root_landing.py      # another tree, laid out as installed

The case is tests/test_stability.py's (`_into_tooth_root`: offsets in units of the square's side
A from the root at (A, 0), negative over the flank; the square turned by pi/4 + tilt, lifted until
it is 2e-7 m clear). Every step, each vertex of the square inside the wall (shapely) without a
loaded contact with it counts: a node below a concave corner that no candidate holds (docs/model.md
"Concave corners"). CPU, one process, a few seconds a run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import shapely

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from scenes import kinetic_energy, make  # noqa: E402
from test_stability import A, _into_tooth_root, _tooth_wall  # noqa: E402

from gouge_warp.model import ContactOptions, ModelBuilder  # noqa: E402


def landing(offset: float, tilt: float, dt_safety: float, duration_steps_at_07: int = 1600,
            options: ContactOptions | None = None) -> tuple[float, float]:
    """Final KE/E0 - 1 and the deepest uncontacted vertex inside the wall (m)."""
    target = _tooth_wall()
    b = ModelBuilder()
    b.add_body(_into_tooth_root(offset * A, tilt), velocity=(0.0, -100.0), name="projectile")
    b.add_wall(target, name="target")
    model, sim, state, control = make(b, "cpu", dt_safety=dt_safety, gamma=0.0, mu_p=0.0, options=options)
    e0 = kinetic_energy(model, state)
    wall, slots = shapely.Polygon(target), model.slots
    deepest = 0.0
    for _ in range(int(duration_steps_at_07 * 0.7 / dt_safety)):
        sim.run(state, control, 1)
        partner, gap = state.contacts.slot_partner.numpy(), state.contacts.candidate_gap.numpy()
        touching = {int(s) // slots for s in np.flatnonzero((partner == 1) & (gap < 0))}
        for i, v in enumerate(model.body_vertices_world(state.body_q.numpy())[0]):  # (node i is vertex i)
            p = shapely.Point(v)
            if i not in touching and wall.contains(p):
                deepest = max(deepest, wall.exterior.distance(p))
    return kinetic_energy(model, state) / e0 - 1.0, deepest


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--offsets", type=float, nargs="+", default=[-1e-5, -1e-3, 0.0, 0.02, -0.02],
                    help="the corner's offset from the root, in units of A")
    ap.add_argument("--tilts", type=float, nargs="+", default=[0.0, -0.05, -0.3], help="rad")
    ap.add_argument("--dt-safety", type=float, nargs="+", default=[0.7, 0.2, 0.05])
    ap.add_argument("--corner-wedge", action="store_true",
                    help="the prototype wedge against both sides of a convex corner (ContactOptions.corner_wedge)")
    args = ap.parse_args()
    options = ContactOptions(corner_wedge=args.corner_wedge)
    print("| offset (A), tilt (rad) | " + " | ".join(f"KE/E0 - 1 at dt_safety {d:g} (deepest uncontacted, m)"
                                                      for d in args.dt_safety) + " |")
    print("| --- |" + " --- |" * len(args.dt_safety))
    for offset in args.offsets:
        for tilt in args.tilts:
            runs = (landing(offset, tilt, x, options=options) for x in args.dt_safety)
            cells = [f"{100 * e:+.2f} % ({d:.1e})" for e, d in runs]
            print(f"| {offset:g}, {tilt:g} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
