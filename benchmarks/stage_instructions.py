"""Instructions per step of each stage, counted by valgrind's callgrind: an A/B measure of the
CPU path that a shared, noisy machine cannot blur (wall-clock pairs of the same code differed
by 2x there; instruction counts repeat to a few parts in 1e4).

    python benchmarks/stage_instructions.py --n 1000 [--steps 200] [--repeats 5]
    python benchmarks/stage_instructions.py --scene brazilian          # the main job's disc
    PYTHONPATH=/tmp/old python benchmarks/stage_instructions.py --n 1000   # the other tree

The script re-runs itself under ``valgrind --tool=callgrind --instr-atstart=no``: the packing
of throughput.py (unbonded hexagons pressed by a wall), or the Brazilian disc as its scene
builds it (bonded; platens not yet loading it), is built and stepped ``--steps`` steps
uninstrumented, then each stage's recorded launches are replayed ``--repeats`` times with
instrumentation switched on around them (callgrind_control), one stage after another. Reported:
instructions per step of each stage and per body. Counts are not times (cache misses and
branch mispredictions are not in them), so they compare two versions of the same kernels, not
a CPU against a GPU. The first launch of a kernel is not counted (it is replayed once before).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _inner(args) -> int:
    sys.path.insert(0, str(HERE))
    import warp as wp

    from common import stage_commands, stage_scene

    wp.config.quiet = True
    model, sim, state, control = stage_scene(args.scene, args.n, args.preset)
    args.n = model.n_bodies
    sim.run(state, control, args.steps)
    stages = stage_commands(model, sim, state, control)
    for name, cmds in stages.items():
        for cmd in cmds:  # once uncounted (first-call costs)
            cmd.launch()
        subprocess.run(["callgrind_control", "-z", str(os.getpid())], check=True, capture_output=True)
        subprocess.run(["callgrind_control", "-i", "on", str(os.getpid())], check=True, capture_output=True)
        for _ in range(args.repeats):
            for cmd in cmds:
                cmd.launch()
        subprocess.run(["callgrind_control", "-i", "off", str(os.getpid())], check=True, capture_output=True)
        subprocess.run(["callgrind_control", "-d", name, str(os.getpid())], check=True, capture_output=True)
    Path(args.meta).write_text(json.dumps({"n": args.n, "n_nodes": model.n_nodes, "repeats": args.repeats,
                                           "stages": list(stages)}))
    return 0


def _total_ir(path: Path) -> int:
    """The instruction total of one callgrind dump: its 'totals:' line (the header's 'summary:'
    can read 0 for a dump triggered by callgrind_control)."""
    found = re.findall(r"^totals:\s+(\d+)", path.read_text(errors="replace"), flags=re.M)
    if not found:
        raise ValueError(f"no totals in {path}")
    return int(found[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", choices=("packing", "brazilian"), default="packing",
                    help="throughput.py's hexagon packing (--n bodies) or the Brazilian disc (--preset)")
    ap.add_argument("--preset", default=None, help="with --scene brazilian (default: the main job's disc)")
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=200, help="uninstrumented steps before counting")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--meta", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.inner:
        return _inner(args)
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        print("valgrind (callgrind) is not installed: apt-get install valgrind", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        meta = tmp / "meta.json"
        cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", f"--callgrind-out-file={tmp}/cg.%p",
               sys.executable, str(Path(__file__).resolve()), "--inner", "--scene", args.scene,
               *(["--preset", args.preset] if args.preset else []), "--n", str(args.n), "--steps",
               str(args.steps), "--repeats", str(args.repeats), "--meta", str(meta)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0 or not meta.exists():
            print(res.stderr[-3000:], file=sys.stderr)
            return 1
        info = json.loads(meta.read_text())
        per_step = {}
        for name in info["stages"]:
            dumps = [p for p in tmp.glob("cg.*")
                     if re.search(rf"^desc: Trigger: dump {name}$", p.read_text(errors="replace")[:4000], flags=re.M)]
            if not dumps:
                raise SystemExit(f"no callgrind dump for stage {name}")
            per_step[name] = _total_ir(dumps[0]) / args.repeats
        total = sum(per_step.values())
        n = info["n"]
        print(f"{args.scene} N={n} ({info['n_nodes']} nodes): " + ", ".join(
            f"{k} {v:.4g} Ir ({v / n:.0f}/body)" for k, v in per_step.items())
            + f"; step {total:.4g} Ir, {total / n:.0f}/body", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
