"""Two versions of the code, the same runs, compared bit for bit (the proof a refactor owes).

    python benchmarks/compare_paths.py --old <commit> [--new <commit>|worktree] [--steps 3000]

Each version runs three cases that between them exercise every kernel and scene mechanism:
a bonded Brazilian disc (bonds, breakage log, platen and lateral servo), the small periodic
shear preset (periodic seam, toothed blocks, stress servo with its follow-time damper) and the
small oedometer (walls driven by velocity, record-mean forces). Each run stops at the first
record after ``--steps`` steps (``max_steps``), which writes a checkpoint. Compared exactly:
every dataset of that checkpoint (the whole State and Control), every dataset of run.h5 (model
tables, series, snapshots, events) and series.csv. A version is a commit (extracted with
``git archive``, its kernels/ and scenarios/ placed inside gouge_warp/ as the package-dir
mapping installs them) or ``worktree`` (the installed package). Runs go on the CPU unless
``--device`` says otherwise; on CUDA the atomics' order may differ between launches, so the
comparison is meaningful there only for the same code (an identity check of the tooling).

Writes benchmarks/results/compare_paths.json: per case, whether it matched, the first few
differing datasets, and the SHA-256 of each state field (the fingerprint that
tests/test_paths_identical.py checks the current code against).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]

# (case name, scene, preset, steps at --steps 3000 (scaled with it), extra settings). Faster
# approaches and shorter servo phases so that a few seconds of CPU see every phase: the disc
# breaks bonds; the shear goes through approach, ramp, hold and into shear (bonds break); the
# oedometer approaches, loads and finishes at its final strain.
CASES = (
    ("brazilian-bonded", "brazilian", "tiny", 6000, {}),
    ("shear-periodic-servo", "shear", "small", 30000,
     dict(approach_velocity=5, ramp_time=2e-6, hold_window=1e-6, max_hold_time=3e-6, shear_velocity=1)),
    ("oedometer-small", "oedometer", "small", 25000, dict(approach_velocity=5, wall_velocity=5)),
)
# attributes and datasets that name the machine, the commit or the wall clock, not the physics
VOLATILE = ("created", "code_commit", "code_version", "host", "sha256", "extra_json", "wall_time", "device")


def extract(commit: str, dest: Path) -> Path:
    """The package of ``commit`` laid out as installed: gouge_warp/{kernels,scenarios} inside."""
    shutil.rmtree(dest, ignore_errors=True)
    dest.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    for sub in ("kernels", "scenarios"):
        shutil.move(str(dest / sub), str(dest / "gouge_warp" / sub))
    return dest


def run_case(pythonpath: str | None, scene: str, preset: str, extra: dict, steps: int, device: str,
             out: Path) -> None:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    env["GOUGE_WARP_COMMIT"] = "compare"
    sets = dict(max_steps=steps, vtk="false", device=device, checkpoint_every_s=1e9, snapshot_every=20) | extra
    cmd = [sys.executable, "-m", "gouge_warp", "run", scene, "--preset", preset, "--out", str(out), "--quiet"]
    for k, v in sets.items():
        cmd += ["--set", f"{k}={v}"]
    # from a neutral folder: the source tree's gouge_warp/ must not shadow the package
    res = subprocess.run(cmd, env=env, cwd=tempfile.gettempdir(), capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{res.stdout[-3000:]}\n{res.stderr[-3000:]}")


def datasets(path: Path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and not any(v in name for v in VOLATILE):
                out[name] = obj[()]
        f.visititems(visit)
    return out


def same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind in "fciub":
        return a.tobytes() == b.tobytes()  # bit for bit: -0.0 != 0.0, NaN payloads count
    return bool(np.all(a == b))


def newest_checkpoint(run: Path) -> Path:
    return sorted((run / "checkpoints").glob("ckpt_*.h5"))[-1]


def state_fingerprint(ckpt: Path) -> dict[str, str]:
    with h5py.File(ckpt, "r") as f:
        return {f"{group}/{name}": hashlib.sha256(np.ascontiguousarray(f[group][name][()]).tobytes()).hexdigest()
                for group in ("state", "control") for name in sorted(f[group])}


def compare(a: Path, b: Path) -> list[str]:
    diffs = []
    for label, pa, pb in (("checkpoint", newest_checkpoint(a), newest_checkpoint(b)),
                          ("run.h5", a / "run.h5", b / "run.h5")):
        if pa.name != pb.name:
            diffs.append(f"{label}: {pa.name} vs {pb.name}")
            continue
        da, db = datasets(pa), datasets(pb)
        for name in sorted(set(da) | set(db)):
            if label == "checkpoint" and name.startswith("packing/") and name in db and name not in da:
                continue  # a table the new path adds to the checkpoint's copy of the model: no state moved
            if name not in da or name not in db:
                diffs.append(f"{label}:{name} only in {'new' if name in db else 'old'}")
            elif not same(da[name], db[name]):
                diffs.append(f"{label}:{name} differs")
    if (a / "series.csv").read_bytes() != (b / "series.csv").read_bytes():
        diffs.append("series.csv differs")
    return diffs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", required=True, help="commit of the old path")
    ap.add_argument("--new", default="worktree", help="commit of the new path, or 'worktree' (installed package)")
    ap.add_argument("--steps", type=int, default=3000, help="scales every case's length (3000: as listed)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--cases", nargs="*", default=[c[0] for c in CASES])
    ap.add_argument("--work", type=Path, default=None, help="keep the run folders here")
    ap.add_argument("--report", type=Path, default=ROOT / "benchmarks" / "results" / "compare_paths.json",
                    help="where the JSON report goes")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="compare_paths_"))
    paths = {}
    for side, ref in (("old", args.old), ("new", args.new)):
        paths[side] = None if ref == "worktree" else str(extract(ref, work / f"src-{side}"))
    report = dict(old=args.old, new=args.new, steps=args.steps, device=args.device, cases={})
    ok = True
    for name, scene, preset, steps, extra in CASES:
        if name not in args.cases:
            continue
        steps = max(1, steps * args.steps // 3000)
        runs = {}
        for side in ("old", "new"):
            runs[side] = work / f"{name}-{side}"
            shutil.rmtree(runs[side], ignore_errors=True)
            run_case(paths[side], scene, preset, extra, steps, args.device, runs[side])
        diffs = compare(runs["old"], runs["new"])
        ok &= not diffs
        report["cases"][name] = dict(scene=scene, preset=preset, steps=steps, identical=not diffs, differences=diffs[:20],
                                     checkpoint=newest_checkpoint(runs["new"]).name,
                                     state_sha256=state_fingerprint(newest_checkpoint(runs["new"])))
        print(f"{name}: {'bit-identical' if not diffs else f'{len(diffs)} differences: ' + '; '.join(diffs[:5])}",
              flush=True)
    dest = args.report
    dest.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {dest}; run folders in {work}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
