"""The memory-bandwidth floor of a step, and the fraction of it a run achieves (#14).

A step must at least read every array it depends on and write every array it changes, once.
This counts those bytes per subgrain from the declared arrays (gouge_warp/declared.py rows of
Model, State and Contacts), measures the device's streaming bandwidth with a copy kernel, and
divides: floor time = bytes / bandwidth; achieved fraction = floor time / measured step time.

Two floors, since the step is split into kernels that hand each other arrays:
- ``state``: what any implementation must move, each array once: the bodies' poses,
  velocities and forces, the node frames, the model's contour and bond constants, the node
  candidate lists, and the contact history of the slots that hold a contact (an empty slot
  costs its partner id only);
- ``as designed``: the same plus this code's hand-over arrays (the narrowphase writes a
  candidate_* row per found contact that the law reads back; the node frames are written by
  one kernel and read by the next).
Both assume perfect caching (every segment a node tests read once, not once per node), so the
achieved fraction is an upper bound on how close to memory-bound a step is.

    python benchmarks/bandwidth_floor.py --device cpu --case packing bonded brazilian --n 4000
    python benchmarks/bandwidth_floor.py --device cuda --case packing bonded --n 64000 1000000

Appends records (benchmark "bandwidth_floor") to benchmarks/results/bandwidth_floor.json.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import base_record, save_records, stage_scene  # noqa: E402

import warp as wp  # noqa: E402

# Per step, outside a grid rebuild: which arrays are read (r) and written (w), and over which
# rows: "all" of them, or "occupied" (slot rows holding a contact), or "listed" (the used
# entries of the node candidate lists).
MODEL_READ = ("body_inv_mass", "body_inv_inertia", "body_kinematic", "node_body", "node_next", "node_prev",
              "node_local", "node_normal_local", "seg_active", "seg_length", "body_node_first", "body_node_count",
              "bond_segment", "bond_gap0", "bond_lc", "bond_xi0", "bond_wedge")
STATE = {"body_q": "rw", "body_qd": "rw", "body_f": "rw", "body_f_last": "w", "body_f_sum": "rw",
         "node_offset": "w", "node_normal": "w", "bond_intact": "r"}
CONTACTS_ALL = {"build_q": "r", "node_list_count": "r", "slot_partner": "rw"}
CONTACTS_OCCUPIED = {"slot_tangential": "rw", "slot_bond": "rw", "slot_fn": "w", "slot_ft": "w", "slot_lc": "rw",
                     "slot_gap": "rw", "slot_wedge": "rw"}
# the hand-over arrays of the split (as designed): written by one kernel, read by the next
HANDOVER_OCCUPIED = ("candidate_partner", "candidate_segment", "candidate_gap", "candidate_normal", "candidate_arm_b",
                     "candidate_xi", "candidate_tangential", "candidate_lc", "candidate_bond", "candidate_wedge",
                     "candidate_score")
HANDOVER_ALL = ("node_offset", "node_normal")  # read back by the narrowphase and the law


def itemsize(arr) -> int:
    return int(wp.types.type_size_in_bytes(arr.dtype))


def floor_bytes(model, state) -> dict:
    """Bytes one step must move: {'state': ..., 'as_designed': ..., 'rows': {...}}."""
    c = state.contacts
    occupied = int((c.slot_partner.numpy() >= 0).sum())
    counts = c.node_list_count.numpy()
    listed = int(counts[counts > 0].sum())
    moved = 0
    for name in MODEL_READ:
        a = getattr(model, name)
        if name.startswith("bond_") and model.n_bonds == 0:
            continue
        moved += a.size * itemsize(a)
    for name, rw in STATE.items():
        a = getattr(state, name)
        if name == "bond_intact" and model.n_bonds == 0:
            continue
        moved += len(rw) * a.size * itemsize(a)
    for name, rw in CONTACTS_ALL.items():
        a = getattr(c, name)
        moved += len(rw) * a.size * itemsize(a)
    for name, rw in CONTACTS_OCCUPIED.items():
        moved += len(rw) * occupied * itemsize(getattr(c, name))
    moved += listed * 4  # node_list_items, int32
    extra = sum(2 * occupied * itemsize(getattr(c, name)) for name in HANDOVER_OCCUPIED)
    extra += sum(getattr(state, name).size * itemsize(getattr(state, name)) for name in HANDOVER_ALL)
    return dict(state=moved, as_designed=moved + extra, occupied_slots=occupied, listed_items=listed)


@wp.kernel(enable_backward=False)
def _copy(src: wp.array(dtype=wp.float64), dst: wp.array(dtype=wp.float64)):
    i = wp.tid()
    dst[i] = src[i]


def stream_bandwidth(device: str, mib: int, repeats: int) -> float:
    """Bytes per second of a plain copy (one read, one write per element), best of repeats."""
    n = mib * (1 << 20) // 8
    src = wp.full(n, 1.0, dtype=wp.float64, device=device)
    dst = wp.zeros(n, dtype=wp.float64, device=device)
    wp.launch(_copy, dim=n, inputs=[src, dst], device=device)
    best = float("inf")
    for _ in range(repeats):
        wp.synchronize_device(device)
        t0 = time.perf_counter()
        wp.launch(_copy, dim=n, inputs=[src, dst], device=device)
        wp.synchronize_device(device)
        best = min(best, time.perf_counter() - t0)
    return 2 * n * 8 / best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--case", nargs="+", choices=("packing", "bonded", "brazilian"), default=["packing", "bonded"])
    ap.add_argument("--n", type=int, nargs="+", default=[4000], help="bodies (packing and bonded cases)")
    ap.add_argument("--warmup", type=int, default=1000, help="steps before counting (the packing pressed together)")
    ap.add_argument("--steps", type=int, default=1000, help="timed steps")
    ap.add_argument("--stream-mib", type=int, default=None, help="copy size of the bandwidth test (default: 64 MiB "
                    "on the CPU, 1024 MiB on a GPU)")
    ap.add_argument("--no-save", action="store_true")
    a = ap.parse_args(argv)
    from gouge_warp.device import device_description, resolve_device

    device = resolve_device(a.device)
    mib = a.stream_mib or (64 if device == "cpu" else 1024)
    bw = stream_bandwidth(device, mib, repeats=5)
    print(f"{device_description(device)}: copy bandwidth {bw / 1e9:.1f} GB/s ({mib} MiB)", flush=True)
    records = []
    for case in a.case:
        for n in a.n if case != "brazilian" else [None]:
            model, sim, state, control = stage_scene(case, n, None, device)
            sim.run(state, control, a.warmup)
            wp.synchronize_device(device)
            t0 = time.perf_counter()
            sim.run(state, control, a.steps)
            wp.synchronize_device(device)
            step = (time.perf_counter() - t0) / a.steps
            fb = floor_bytes(model, state)
            nb = model.n_dynamic
            rec = base_record("bandwidth_floor", device_description(device)) | dict(
                case=case, n_subgrains=nb, n_nodes=model.n_nodes, n_bond_rows=model.n_bonds, steps=a.steps,
                step_s=step, stream_bandwidth_bytes_per_s=bw, stream_mib=mib, **fb,
                bytes_per_subgrain_state=fb["state"] / nb, bytes_per_subgrain_as_designed=fb["as_designed"] / nb,
                floor_fraction_state=fb["state"] / bw / step, floor_fraction_as_designed=fb["as_designed"] / bw / step)
            records.append(rec)
            print(f"{case} N={nb}: {rec['bytes_per_subgrain_state']:.0f} B/subgrain ({rec['bytes_per_subgrain_as_designed']:.0f} "
                  f"as designed) -> floor {fb['state'] / bw * 1e6:.1f} us ({fb['as_designed'] / bw * 1e6:.1f}); step "
                  f"{step * 1e6:.1f} us: {rec['floor_fraction_state']:.1%} of the floor ({rec['floor_fraction_as_designed']:.1%} "
                  f"as designed); {fb['occupied_slots'] / model.n_nodes:.2f} contacts/node", flush=True)
    return save_records("bandwidth_floor", records, a.no_save)


if __name__ == "__main__":
    raise SystemExit(main())
