"""Where an undamped, frictionless packing gains or loses its energy, step by step.

    python benchmarks/energy_attribution.py --dt-safety 0.7 --seeds 0..14 --steps 20000

The box of benchmarks/energy_vs_dt.py (nine hexagons rattling, seeds whose box starts without
overlap). Symplectic Euler keeps, for linear springs, the discrete energy

    H_n = K(v_{n-1/2}) + sum over contacts of f(x_{n-1}) delta(x_n) / 2

exactly (f the spring force of a contact, delta its overlap; v_{n-1/2} the velocity that took
x_{n-1} to x_n), so between steps where nothing changes H moves only by the rotations'
nonlinearity. Each step's change of H is put in one of three bins, by what the contacts did
in the two steps it spans:

* "segment switch": a loaded contact moved to another segment of the same partner (a vertex
  passing the bisector of the partner's corner, where the overlap's gradient turns);
* "entry/exit": a contact closed or opened (the stiffness switches on or off mid-step);
* "steady": neither.

It prints, per seed, the steps of each bin, their net change and their sum of |change|, in
units of the initial kinetic energy. CPU, one process; slow (it reads the slots every step).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from scenes import kinetic_energy, random_packing  # noqa: E402
from test_stability import A, KN  # noqa: E402

from gouge_warp.detection import check_initial_overlaps  # noqa: E402
from gouge_warp.laws import ContactLaw  # noqa: E402
from gouge_warp.scenarios.sweep import parse_seeds  # noqa: E402
from gouge_warp.simulator import Simulator  # noqa: E402

BINS = ("segment switch", "entry/exit", "steady")


def contacts(model, state) -> tuple[dict, dict, dict]:
    """This step's loaded contacts keyed by (node, partner): their segment, force (N/m) and
    overlap (m), the latter for every occupied slot."""
    c, slots = state.contacts, model.slots
    partner = c.slot_partner.numpy()
    fn, seg, gap = c.slot_fn.numpy(), c.candidate_segment.numpy(), c.candidate_gap.numpy()
    occupied = np.flatnonzero(partner >= 0)
    loaded = occupied[fn[occupied] > 0]
    segment = {(s // slots, int(partner[s])): int(seg[s]) for s in loaded}
    force = {(s // slots, int(partner[s])): float(fn[s]) for s in loaded}
    overlap = {(s // slots, int(partner[s])): max(0.0, -float(gap[s])) for s in occupied}
    return segment, force, overlap


def attribute(model, dt_safety: float, steps: int) -> dict:
    sim = Simulator(model, dt_safety=dt_safety, check_interval=1000)
    state, control = model.state(), model.control()
    e0 = kinetic_energy(model, state)
    out = {k: [0, 0.0, 0.0] for k in BINS}
    seg1 = seg2 = {}
    force1, kin1, h1 = {}, None, None
    for _ in range(steps):
        sim.step(state, control)  # forces at x_n (this step's slots), then v_{n+1/2}, x_{n+1}
        seg0, force0, overlap0 = contacts(model, state)
        h0 = None
        if kin1 is not None:
            h0 = (kin1 + sum(0.5 * f * overlap0.get(key, 0.0) for key, f in force1.items())) / e0
        if h0 is not None and h1 is not None:
            switched = any(seg0[k] != seg1[k] for k in seg0 if k in seg1) or any(
                seg1[k] != seg2[k] for k in seg1 if k in seg2)
            changed = set(seg0) != set(seg1) or set(seg1) != set(seg2)
            b = BINS[0] if switched else (BINS[1] if changed else BINS[2])
            out[b][0] += 1
            out[b][1] += h0 - h1
            out[b][2] += abs(h0 - h1)
        kin1, force1, h1 = kinetic_energy(model, state), force0, h0
        seg2, seg1 = seg1, seg0
    out["final"] = h1 - 1.0
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dt-safety", type=float, default=0.7)
    ap.add_argument("--seeds", default="0..14", help="sample seeds tried, e.g. 0..14 or 0,2,5")
    ap.add_argument("--steps", type=int, default=20_000)
    args = ap.parse_args()
    law = ContactLaw(k_n=KN, k_t=KN, gamma=0.0, mu_p=0.0)
    print(f"dt_safety {args.dt_safety:g}, {args.steps} steps; changes of H in units of E0 "
          "(steps, net, sum of |change|)")
    for seed in parse_seeds(args.seeds):
        model = random_packing(3, A, seed=seed, speed=2.0, box=True).finalize(law, device="cpu")
        if check_initial_overlaps(model, tolerance=0.0):
            continue
        r = attribute(model, args.dt_safety, args.steps)
        print(f"seed {seed}: final H/E0 - 1 = {r['final']:+.4f}; "
              + "; ".join(f"{b}: {r[b][0]}, {r[b][1]:+.4f}, {r[b][2]:.4f}" for b in BINS), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
