"""Throughput: subgrain-steps per second of a dense packing of unbonded hexagons compressed
between walls (and a periodic variant), per device and precision mode; ``--case bonded``: a
loaded packing of bonded hexagonal subgrains in grains of ~40 (benchmarks/common.py's
bonded_packing: every bond and grain contact under load, ~40 MPa after 3000 steps).

    python benchmarks/throughput.py --device cpu --n 1000 4000 --steps 2000
    python benchmarks/throughput.py --device cpu --n 1000 --lammps     # side by side with LAMMPS
    python benchmarks/throughput.py --device cuda --case bonded --n 1000 16000 250000 1000000 --precision float64

Every run appends records to benchmarks/results/throughput.json (see benchmarks/RESULTS.md).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import base_record, bonded_packing, hexagon_packing, save_records  # noqa: E402

from gouge_warp.device import device_description, resolve_device  # noqa: E402
from gouge_warp.laws import ContactLaw  # noqa: E402
from gouge_warp.model import ModelBuilder  # noqa: E402
from gouge_warp.simulator import Simulator  # noqa: E402

R = 5e-6  # hexagon circumradius, m
# the bonded case: the Brazilian scene's law (kernels/contact_law.py; SCENARIOS.md A)
BONDED_LAW = dict(k_n=5.6e15, k_t=5.6e15, mu_p=0.5, gamma=0.3, k_bond=5.6e15, t_bond=300e6, c_bond=300e6, gap_ini=4e-10)


def measure(n: int, steps: int, device: str, precision: str, periodic: bool, warmup: int = 1000,
            builder=None, case: str = "hexagons", conditional: bool | None = None, graph_steps: int = 16) -> dict:
    t_build = time.perf_counter()
    if builder is None:  # the packing is built once per (n, periodic) by main(): it is slow in Python
        builder = build_case(case, n, periodic)
    if case == "bonded":
        law = ContactLaw(**BONDED_LAW)
    else:
        law = ContactLaw(k_n=1e15, k_t=1e15, mu_p=0.5, gamma=0.3)
    model = builder.finalize(law, device=device, precision=precision)
    t_build = time.perf_counter() - t_build
    sim = Simulator(model, dt_safety=0.5, check_interval=500, conditional_rebuild=conditional, graph_steps=graph_steps)
    state, control = model.state(), model.control()
    sim.run(state, control, warmup)  # compiles, and presses the packing into contact
    import warp as wp

    wp.synchronize_device(model.device)
    t0 = time.perf_counter()
    sim.run(state, control, steps)
    wp.synchronize_device(model.device)
    wall = time.perf_counter() - t0
    contacts = int((state.contacts.slot_lc.numpy() > 0).sum())
    rec = dict(case=case, n_subgrains=n, steps=steps, wall_time_s=wall, subgrain_steps_per_s=n * steps / wall,
               precision=precision, periodic=periodic, contacts_per_body=contacts / n,
               grid_rebuilds=sim.rebuilds(state), dt_s=sim.dt, finalize_s=t_build,
               conditional_rebuild=sim.conditional_rebuild, graph_steps=sim.graph_steps)
    if case == "bonded":
        # the load: the top wall's stress (its last step's force over the slab's width) and
        # the bonds still intact, so a record shows that the packing was loaded, not broken up
        top = model.body_names.index("top")
        width = float(np.ptp(model.input_vertices_np[: model.input_vertex_start_np[n], 0]))
        rec["top_wall_stress_pa"] = float(state.body_f_last.numpy()[top][1] / width)  # (compression > 0)
        rec["n_bond_rows"] = model.n_bonds
        rec["bonds_intact_fraction"] = float(state.bond_intact.numpy().mean())
    return rec


def build_case(case: str, n: int, periodic: bool):
    if case == "bonded":
        return bonded_packing(ModelBuilder, n, R, seed=1)[0]
    return hexagon_packing(ModelBuilder, n, R, seed=1, periodic=periodic, wall_speed=2.0)[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--device", default="auto")
    p.add_argument("--case", choices=["hexagons", "bonded"], default="hexagons",
                   help="unbonded hexagons (default) or the loaded bonded packing (walls only, no periodic variant)")
    p.add_argument("--n", type=int, nargs="+", default=[1000, 4000])
    p.add_argument("--conditional", choices=["auto", "on", "off"], default="auto",
                   help="the rebuild's launches in a conditional graph node (auto: on the CPU only; on CUDA "
                        "conditional nodes need a recent driver)")
    p.add_argument("--graph-steps", type=int, default=16, help="steps per captured graph (#14: do more pay?)")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--precision", nargs="+", default=["float64", "float32"], choices=["float64", "float32"])
    p.add_argument("--periodic", choices=["no", "yes", "both"], default="both")
    p.add_argument("--lammps", action="store_true", help="also run LAMMPS body/rounded/polygon (CPU, same N)")
    p.add_argument("--lammps-repeats", type=int, default=1, help="timed LAMMPS repeats (median)")
    p.add_argument("--no-save", action="store_true")
    a = p.parse_args(argv)
    device = resolve_device(a.device)
    desc = device_description(device)
    records = []
    periodic = {"no": [False], "yes": [True], "both": [False, True]}[a.periodic]
    if a.case == "bonded":
        if a.lammps:
            p.error("--lammps compares the unbonded hexagons only (LAMMPS's body/rounded/polygon has no bonds)")
        periodic = [False]
    for n in a.n:
        for per in periodic:
            t_build = time.perf_counter()
            builder = build_case(a.case, n, per)
            t_build = time.perf_counter() - t_build
            for prec in a.precision:
                cond = {"auto": None, "on": True, "off": False}[a.conditional]
                r = base_record("throughput", desc) | measure(n, a.steps, device, prec, per, builder=builder,
                                                              case=a.case, conditional=cond, graph_steps=a.graph_steps)
                r["build_s"] = t_build
                records.append(r)
                load = (f", top wall {r['top_wall_stress_pa'] / 1e6:.1f} MPa, {r['bonds_intact_fraction']:.4f} of bonds "
                        "intact" if a.case == "bonded" else "")
                print(f"N={n:7d} {a.case} {prec} periodic={per!s:5}: {r['subgrain_steps_per_s']:.3e} subgrain-steps/s "
                      f"({r['wall_time_s']:.2f} s for {a.steps} steps, {r['contacts_per_body']:.2f} contacts/body"
                      f"{load}; build {t_build:.2f} s, finalize {r['finalize_s']:.2f} s)", flush=True)
        if a.lammps:
            from peers.lammps_polygon import lammps_available, run_lammps

            if not lammps_available():
                print("LAMMPS with body/rounded/polygon is not installed (apt-get install lammps)")
                continue
            ours = next(r for r in records if r["n_subgrains"] == n and r["precision"] == "float64"
                        and not r["periodic"])
            lmp = run_lammps(n, a.steps, repeats=a.lammps_repeats)
            rec = dict(ours) | {k: v for k, v in lmp.items() if k.startswith("lammps")}
            rec["benchmark"] = "throughput_vs_lammps"
            rec["ratio_vs_lammps"] = ours["subgrain_steps_per_s"] / lmp["lammps_body_steps_per_s"]
            rec["lammps_input"] = "benchmarks/peers/in.polygon_compress"
            records.append(rec)
            print(f"N={n:7d} LAMMPS: {lmp['lammps_body_steps_per_s']:.3e} body-steps/s; "
                  f"ours/LAMMPS = {rec['ratio_vs_lammps']:.2f}", flush=True)
    return save_records("throughput", records, a.no_save)


if __name__ == "__main__":
    raise SystemExit(main())
