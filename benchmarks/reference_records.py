"""Speed records of the reference runs (#14's "gouge_reference" and "brazilian_reference"), read
from their run folders: steps, wall time, steps/s and subgrain-steps/s, device, commit, and
whether the run finished or how far it got.

    python benchmarks/reference_records.py docs/results/oedometer-reference-gpu \\
        docs/results/shear-reference-first-partial runs/brazilian-reference-1mms-cpu

A finished run's steps and wall time come from its summary.json (all segments added up). A run
stopped at its wall-time limit has no summary: its segments are read from run.log, each from
the line that starts it (the scene line, or "resumed from") to its stop line ("stopped at the
wall-time limit ... at step N", or an error), so its wall time includes building the scene.
Appends to benchmarks/results/reference_runs.json, one record per folder and reading; the
records name the folder, so a later reading of the same run (resumed further) is a new record.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import base_record, save_records  # noqa: E402

BENCHMARK = {"brazilian": "brazilian_reference", "shear": "gouge_reference", "oedometer": "oedometer_reference"}
# run.log's segments: the parser `gouge-warp status` reads them with
from gouge_warp.scenarios.run_status import log_segments as segments  # noqa: E402


def _from_checkpoint(folder: Path, rec: dict) -> dict:
    """The record of a run folder packed while its run was still going (no summary, no segment
    that stopped): its newest checkpoint's step, simulated time and the run's wall time up to it."""
    import h5py

    from gouge_warp.io.checkpoint import latest_checkpoint
    from gouge_warp.scenarios.run_status import checkpoint_clock

    newest = latest_checkpoint(folder)
    clock = checkpoint_clock(newest) if newest is not None else None
    if clock is None:
        raise ValueError(f"{folder}: no summary.json, no segment that stopped at its wall-time limit and no "
                         "checkpoint with its clock")
    step, wall, _ = clock
    with h5py.File(newest, "r") as f:
        t = float(f.attrs["time"])
    return rec | dict(finished=False, steps=step, simulated_time_s=t, wall_time_s=wall,
                      wall_time_from=f"the run's wall time at its newest checkpoint, {newest.name} (the folder "
                                     "was packed while the run went on)")


def _by_device(rec: dict, segs: list[dict]) -> None:
    """A run may move between devices (resume --set device=...): the segments of each device
    apart, where run.log names it (the scene line; a resume's line since 3aafbd0), so that a rate
    is never a blend of a GPU's and a CPU's. Added to rec as ``by_device`` when there are two or
    more devices, or segments whose device the log does not name."""
    by_device: dict = {}
    for g in segs:
        d = by_device.setdefault(g.get("device", "not logged"), dict(segments=0, steps=0, wall_time_s=0.0))
        d["segments"] += 1
        d["steps"] += g["end_step"] - g["first_step"]
        d["wall_time_s"] += (g["end"] - g["start"]).total_seconds()
    for d in by_device.values():
        d["steps_per_s"] = d["steps"] / d["wall_time_s"] if d["wall_time_s"] > 0 else None
    if len(by_device) > 1 or "not logged" in by_device:
        rec["by_device"] = by_device


def record(folder: Path) -> dict:
    cfg = json.loads((folder / "config.json").read_text())
    scene = cfg.get("scene")
    log = (folder / "run.log").read_text() if (folder / "run.log").exists() else ""
    segs = segments(log)
    info = next((s["scene"] for s in segs if "scene" in s), {})
    summary = folder / "summary.json"
    if not info and summary.exists():  # (a folder kept without its run.log)
        s = json.loads(summary.read_text())
        info = dict(n_dynamic=s.get("n_subgrains"), n_bonds=s.get("n_bonds"))
    rec = dict(run_folder=str(folder), scene=scene, preset=cfg.get("preset"), run_commit=cfg.get("code_commit"),
               run_device=cfg.get("device_description"), n_subgrains=info.get("n_dynamic"),
               n_bonds=info.get("n_bonds"), segments=len(segs))
    if summary.exists():
        s = json.loads(summary.read_text())
        rec |= dict(finished=True, steps=int(s["steps"]), wall_time_s=float(s["wall_time_s"]),
                    run_device=s.get("device", rec["run_device"]),
                    products={k: v for k, v in s.items() if isinstance(v, (int, float, bool)) and k not in
                              ("steps", "wall_time_s")})
        # (the last segment ended with the run: its steps run to the summary's; a segment that
        # was cut off mid-run, without a stop line, has no known end and is left out)
        ended = [g for g in segs if "end_step" in g]
        if segs and "end_step" not in segs[-1]:
            ended.append(segs[-1] | dict(end_step=int(s["steps"])))
        _by_device(rec, [g for g in ended if "error" not in g])
    elif not any("end_step" in g for g in segs):
        rec = _from_checkpoint(folder, rec)
    else:
        done = [g for g in segs if "end_step" in g]
        # (a segment that stopped on an error has no timestamp at its end: its steps count, its
        # time is unknown, so the rate is that of the segments that stopped at their limit)
        for g in done:  # the exception's message, from the traceback after the failed line
            if "failed_line" in g and "error" not in g:
                tail = [ln for ln in log.splitlines() if re.match(r"^\S*(Error|Exception): ", ln)]
                g["error"] = (tail[-1] if tail else g["failed_line"])[:300]
                g["timed_failure"] = True
        timed = [g for g in done if "error" not in g or g.get("timed_failure")]
        rec |= dict(finished=False, steps=done[-1]["end_step"], simulated_time_s=done[-1].get("end_time_s"),
                    wall_time_s=sum((g["end"] - g["start"]).total_seconds() for g in timed),
                    timed_steps=sum(g["end_step"] - g["first_step"] for g in timed),
                    wall_time_from="run.log timestamps of the segments stopped at their limit (building included)")
        if "error" in done[-1]:
            rec["stopped_on"] = done[-1]["error"]
        _by_device(rec, timed)
    rec["steps_per_s"] = rec.get("timed_steps", rec["steps"]) / rec["wall_time_s"]
    if rec["n_subgrains"]:
        rec["subgrain_steps_per_s"] = rec["steps_per_s"] * rec["n_subgrains"]
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--no-save", action="store_true")
    a = ap.parse_args(argv)
    records = []
    for folder in a.folders:
        r = record(folder)
        records.append(base_record(BENCHMARK.get(r["scene"], f"{r['scene']}_reference"), r["run_device"]) | r)
        state = "finished" if r["finished"] else f"stopped at step {r['steps']}" + (
            " on an error" if "stopped_on" in r else f" (t = {r['simulated_time_s']:.3g} s)")
        print(f"{folder}: {r['scene']}, {r['n_subgrains']} subgrains, {r['run_device']}, {r['run_commit']}: {state}; "
              f"{r.get('timed_steps', r['steps'])} steps in {r['wall_time_s']:.0f} s over {r['segments']} segment(s): "
              f"{r['steps_per_s']:.3g} steps/s, {r.get('subgrain_steps_per_s', float('nan')):.3g} subgrain-steps/s")
        for dev, d in r.get("by_device", {}).items():
            rate = f"{d['steps_per_s']:.3g} steps/s" if d["steps_per_s"] else "no rate"
            print(f"  on {dev}: {d['segments']} segment(s), {d['steps']} steps in {d['wall_time_s']:.0f} s, {rate}")
    return save_records("reference_runs", records, a.no_save)


if __name__ == "__main__":
    raise SystemExit(main())
