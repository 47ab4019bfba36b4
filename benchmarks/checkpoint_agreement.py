"""Two devices stepping on from one checkpoint: how far apart their states drift, and how fast.

    python benchmarks/checkpoint_agreement.py step RUN_DIR --device cpu --steps 10000 --every 500 --out cpu.npz
    python benchmarks/checkpoint_agreement.py step RUN_DIR --device cuda ... --out cuda.npz   (on the GPU machine)
    python benchmarks/checkpoint_agreement.py compare cpu.npz cuda.npz

A device comparison of a whole run needs both devices to build the same sample, and two machines
may generate it differently (benchmarks/device_agreement.py found a small shear's subgrains
5.2e-7 m apart). Here both start from one state instead: RUN_DIR's newest checkpoint (the
reference gouge's, docs/results/shear-reference-h100, in the middle of its shear), restored as
`gouge-warp resume` restores it, then stepped ``--steps`` steps under the scene's controls as
they stand (the servo and the imposed velocities live in the kernels; no record, phase change or
file is written to RUN_DIR). Every ``--every`` steps the step saves the free bodies' poses, the
walls' mean reactions over the interval (N/m), the broken bonds and the kinetic energy (J/m).

``compare`` reports, per sample, the largest pose difference (m, and as a fraction of the median
subgrain size), the largest wall-reaction difference relative to that wall's reaction, the
broken-bond counts and the kinetic energies, and appends a record with ``benchmark``
"device_agreement_checkpoint" to benchmarks/results/device_agreement.json. On the CPU two runs
are bit-identical; CUDA sums forces with float64 atomics in no fixed order, so the devices start
one round-off apart and a chaotic gouge grows it: the growth rate is what this measures.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import append_records, base_record, restored_scene  # noqa: E402


def step(args) -> int:
    from gouge_warp.device import device_description, init_warp, resolve_device

    if args.steps < 1 or args.every < 1 or args.steps % args.every:
        raise SystemExit(f"--steps ({args.steps}) must be a positive multiple of --every ({args.every})")
    init_warp()
    scene = restored_scene(args.run, args.device)
    model, sim, state, control = scene.model, scene.sim, scene.state, scene.control
    free = model.body_kinematic_np == 0
    walls = np.flatnonzero(~free)
    start = state.step
    poses, reactions, broken, kinetic, steps = [], [], [], [], []
    state.reset_mean_force()
    t0 = time.perf_counter()
    for _ in range(args.steps // args.every):
        sim.run(state, control, args.every)
        poses.append(state.body_q.numpy().astype(np.float64)[free])
        reactions.append(state.mean_force()[walls])
        state.reset_mean_force()
        broken.append(scene.broken_bonds())
        kinetic.append(scene.kinetic_energy())
        steps.append(state.step - start)
    wall_s = time.perf_counter() - t0
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savez(out, poses=np.array(poses), reactions=np.array(reactions), broken=np.array(broken),
             kinetic=np.array(kinetic), steps=np.array(steps), start_step=start, walls=walls,
             subgrain_size=float(np.median(np.sqrt(model.body_area_np[free]))),
             device=device_description(resolve_device(args.device)), run=str(args.run), wall_s=wall_s)
    print(f"{args.run}: {args.steps} steps from step {start} on {args.device} in {wall_s:.1f} s -> {out}")
    return 0


def compare(args) -> int:
    a, b = np.load(args.a), np.load(args.b)
    # (the folder's name: the GPU machine reads it from its own copy of the tree)
    if Path(str(a["run"])).name != Path(str(b["run"])).name or int(a["start_step"]) != int(b["start_step"]):
        raise SystemExit(f"the two files start from different states: {a['run']} at step {int(a['start_step'])}, "
                         f"{b['run']} at step {int(b['start_step'])}")
    if not np.array_equal(a["steps"], b["steps"]):
        raise SystemExit("the two files sample different steps (use the same --steps and --every)")
    size = float(a["subgrain_size"])
    rows = []
    print(f"{a['run']} from step {int(a['start_step'])}: {a['device']} against {b['device']}")
    print("steps | largest pose difference (m) | of a subgrain | largest wall reaction difference (relative) | "
          "broken bonds | kinetic energy (relative difference)")
    for k, n in enumerate(a["steps"]):
        dq = np.abs(a["poses"][k][:, :2] - b["poses"][k][:, :2]).max()
        ra, rb = a["reactions"][k][:, :2], b["reactions"][k][:, :2]
        scale = np.maximum(np.abs(ra).max(axis=1, keepdims=True), 1e-300)
        dr = float((np.abs(ra - rb) / scale).max())
        ka, kb = float(a["kinetic"][k]), float(b["kinetic"][k])
        dk = abs(ka - kb) / max(abs(ka), 1e-300)
        rows.append(dict(steps=int(n), pose_difference_m=float(dq), pose_difference_subgrains=float(dq / size),
                         reaction_difference=dr, broken_a=int(a["broken"][k]), broken_b=int(b["broken"][k]),
                         kinetic_difference=dk))
        print(f"{int(n)} | {dq:.3e} | {dq / size:.2e} | {dr:.3e} | {int(a['broken'][k])} / {int(b['broken'][k])} | {dk:.3e}")
    if not args.no_save:
        rec = base_record("device_agreement_checkpoint", f"{a['device']} against {b['device']}") | dict(
            run=Path(str(a["run"])).name, start_step=int(a["start_step"]), devices=[str(a["device"]), str(b["device"])],
            wall_s=[float(a["wall_s"]), float(b["wall_s"])], subgrain_size_m=size, samples=rows)
        append_records("device_agreement", [rec])
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="mode", required=True)
    s = sub.add_parser("step", help="step on from RUN_DIR's newest checkpoint on one device, saving samples")
    s.add_argument("run")
    s.add_argument("--device", default="cpu")
    s.add_argument("--steps", type=int, default=10000)
    s.add_argument("--every", type=int, default=500)
    s.add_argument("--out", required=True)
    c = sub.add_parser("compare", help="compare two devices' samples")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--no-save", action="store_true")
    args = ap.parse_args()
    return step(args) if args.mode == "step" else compare(args)


if __name__ == "__main__":
    raise SystemExit(main())
