"""Where a contact force jumps: the tooth-root landing of benchmarks/tooth_root_landing.py at a
small time step, the steps where the projectile's resultant force changes most from one step to
the next, and what every loaded slot did there.

    python benchmarks/force_jumps.py --offset -0.02 --tilt 0 --dt-safety 0.0125 [--top 3]
    (negative numbers in decimal notation: argparse takes "-1e-5" for an option)

At a small step a continuous force field changes little from one step to the next; a change
many times the median one is a jump of the field (a contact moving to another segment, a
length or wedge switching), which the integrator cannot follow however small the step: the
energy error it leaves does not shrink with dt. Each reported step lists the slots whose
segment changed, with their gap, normal and normal force (the force over |gap| says whether the
stiffness jumped too, not only the direction). CPU, one process.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from scenes import kinetic_energy, make  # noqa: E402
from test_stability import A, _into_tooth_root, _tooth_wall  # noqa: E402

from gouge_warp.model import ContactOptions, ModelBuilder  # noqa: E402


def slots_now(model, state) -> dict:
    """Every occupied candidate slot: (node, partner) -> (segment, gap, normal, normal force)."""
    c, slots = state.contacts, model.slots
    part, seg, gap = c.candidate_partner.numpy(), c.candidate_segment.numpy(), c.candidate_gap.numpy()
    nrm, fn = c.candidate_normal.numpy(), c.slot_fn.numpy()
    return {(int(s // slots), int(part[s])): (int(seg[s]), float(gap[s]), tuple(round(float(x), 5) for x in nrm[s]), float(fn[s]))
            for s in np.flatnonzero(part >= 0)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--offset", type=float, default=-0.02, help="the corner's offset from the root, in units of A")
    ap.add_argument("--tilt", type=float, default=0.0, help="rad")
    ap.add_argument("--dt-safety", type=float, default=0.0125)
    ap.add_argument("--top", type=int, default=3, help="how many of the largest jumps to show")
    ap.add_argument("--corner-wedge", action="store_true",
                    help="the prototype wedge against both sides of a convex corner (ContactOptions.corner_wedge)")
    args = ap.parse_args()
    b = ModelBuilder()
    b.add_body(_into_tooth_root(args.offset * A, args.tilt), velocity=(0.0, -100.0), name="projectile")
    b.add_wall(_tooth_wall(), name="target")
    model, sim, state, control = make(b, "cpu", dt_safety=args.dt_safety, gamma=0.0, mu_p=0.0,
                                      options=ContactOptions(corner_wedge=args.corner_wedge))
    e0 = kinetic_energy(model, state)
    jumps, f_prev, s_prev = [], None, None
    for k in range(int(1600 * 0.7 / args.dt_safety)):  # (the landing's duration at any step)
        sim.run(state, control, 1)
        f, s = state.body_f_last.numpy()[0].astype(float), slots_now(model, state)
        if f_prev is not None:  # (with every node's position, m)
            pos = state.body_q.numpy()[model.node_body_np][:, :2] + state.node_offset.numpy()
            jumps.append((float(np.linalg.norm(f - f_prev)), k, f_prev, f, s_prev, s, kinetic_energy(model, state) / e0,
                          pos))
        f_prev, s_prev = f, s
    sizes = np.array([j[0] for j in jumps])
    fmax = max(float(np.linalg.norm(j[3])) for j in jumps)
    print(f"offset {args.offset:g} A, tilt {args.tilt:g} rad, dt_safety {args.dt_safety:g}: KE/E0 - 1 after the "
          f"bounce {100 * (kinetic_energy(model, state) / e0 - 1):+.3f} %; largest force {fmax:.4g} N/m, median change "
          f"a step {np.median(sizes[sizes > 0]):.3g} N/m")
    for size, k, fa, fb, sa, sb, ke, pos in sorted(jumps, key=lambda j: -j[0])[: args.top]:
        print(f"step {k}: the projectile's force {np.round(fa[:2], 1)} -> {np.round(fb[:2], 1)} N/m (a change of "
              f"{size / fmax:.1%} of the largest), KE/E0 {ke:.5f}")
        for key in sorted(set(sa) | set(sb)):
            a, c = sa.get(key), sb.get(key)
            if a is None or c is None or a[0] != c[0]:
                def show(x):
                    return "none" if x is None else (f"segment {x[0]}, gap {x[1]:.4e} m, normal {x[2]}, fn {x[3]:.4e} "
                                                      f"N/m, fn/|gap| {x[3] / max(abs(x[1]), 1e-300):.4e} Pa")
                x, y = pos[key[0]]
                print(f"    node {key[0]} (of body {int(model.node_body_np[key[0]])}, at ({x:.4e}, {y:.4e}) m) "
                      f"against body {key[1]}: {show(a)}\n        -> {show(c)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
