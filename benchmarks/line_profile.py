"""Instructions per source line of one stage's kernel on the CPU: where a kernel spends its work.

    python benchmarks/line_profile.py --stage narrowphase                  # the packing, N = 1000
    python benchmarks/line_profile.py --scene brazilian --stage law --top 30
    PYTHONPATH=/tmp/old python benchmarks/line_profile.py --stage narrowphase   # another tree

How: the script re-runs itself under valgrind's callgrind (``--dump-instr=yes``, counting only
around the replays, as stage_instructions.py does) with the kernels compiled with line tables
(``wp.config.cpu_compiler_flags = "-debug-info-kind=line-tables-only -dwarf-version=4"``: -O2,
plus a map from addresses to lines). Warp loads the kernels' object code into
memory itself, so callgrind sees their instructions as anonymous code; their addresses, less
the address of the kernel's first instruction (the lowest one executed: its prologue), are
offsets into the cached ``.o``, which ``addr2line`` turns into lines of the generated C++; each
of those carries the Python line it came from (``<L n>`` comments). An instruction of an
inlined helper (array indexing, vector maths in Warp's headers) is charged to the kernel line
that called it.

Optimised code moves instructions between lines (loads hoisted out of loops, stores sunk), so
read the shares as "roughly here", and confirm a change with stage_instructions.py. The line
tables do not always leave the code as it is: on the Brazilian disc the bonded narrowphase built
with them costs 17 574 Ir a body and step against 11 632 without (stage_instructions.py with the
flags set through a sitecustomize, 5cb5e8c), while for the packing's narrowphase and the law
this tool's totals come out 10-30 % below stage_instructions.py's, which also count the launch
itself. Compare the total printed here with stage_instructions.py's before trusting the
shares of a kernel. The compiled
variants go into Warp's kernel cache beside the normal ones (the flags are part of the key).
"""

from __future__ import annotations

import argparse
import collections
import os
import pickle
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
LINE_TABLES = "-debug-info-kind=line-tables-only -dwarf-version=4"
KERNEL_OF = {"narrowphase": "narrowphase", "law": "contact_law", "integrate": "integrate", "broadphase": "grid_check"}


def _inner(args) -> int:
    sys.path.insert(0, str(HERE))
    import warp as wp

    wp.config.cpu_compiler_flags = LINE_TABLES
    wp.config.quiet = True
    from common import stage_commands, stage_scene

    model, sim, state, control = stage_scene(args.scene, args.n, args.preset)
    sim.run(state, control, args.steps)
    cmds = stage_commands(model, sim, state, control)[args.stage]
    for cmd in cmds:  # once uncounted (first-call costs)
        cmd.launch()
    pid = str(os.getpid())
    subprocess.run(["callgrind_control", "-i", "on", pid], check=True, capture_output=True)
    for _ in range(args.repeats):
        for cmd in cmds:
            cmd.launch()
    subprocess.run(["callgrind_control", "-i", "off", pid], check=True, capture_output=True)
    kernel = args.kernel or KERNEL_OF[args.stage]
    launch = next(c for c in cmds if kernel in c.kernel.key)
    source = sys.modules[launch.kernel.func.__module__].__file__  # the tree that ran
    Path(args.meta).write_text(repr({"cache": str(wp.config.kernel_cache_dir), "module": launch.kernel.module.name,
                                     "n": model.n_bodies, "source": source}))
    return 0


def _anonymous_costs(out: Path) -> dict[int, int]:
    """Self instructions per address of code that belongs to no mapped file (the kernels)."""
    names: dict[str, str] = {}
    costs: collections.Counter = collections.Counter()
    addr = 0
    skip = False
    ob = ""

    def ref(v: str) -> str:
        m = re.match(r"\((\d+)\)(?: (.*))?$", v)
        if not m:
            return v
        if m.group(2):
            names[m.group(1)] = m.group(2)
        return names.get(m.group(1), m.group(1))

    for line in out.read_text().splitlines():
        key = line.split("=", 1)[0]
        if key in ("ob", "cob", "fn", "cfn", "fl", "fi", "fe", "cfl", "cfi", "calls"):
            value = line.split("=", 1)[1]
            if key == "ob":
                ob = ref(value)
            elif key == "cob":
                ref(value)
            elif key == "calls":
                skip = True  # the next cost line is the call's inclusive cost
            continue
        parts = line.split()
        if len(parts) < 3:
            continue
        a = parts[0]
        try:
            if a.startswith("0x"):
                addr = int(a, 16)
            elif a[0] in "+-":
                delta = int(a[1:], 16) if a[1:].startswith("0x") else int(a[1:])
                addr += delta if a[0] == "+" else -delta
            elif a != "*":
                continue
            cost = int(parts[2])
        except ValueError:
            continue
        if skip:
            skip = False
            continue
        costs[(ob, addr)] += cost
    # callgrind files the JIT code under whichever object called into it (libffi here): keep
    # the addresses that lie outside every mapped object, i.e. far above that object's offsets
    by_addr: collections.Counter = collections.Counter()
    for (_, a), c in costs.items():
        by_addr[a] += c
    return by_addr


def _report(args, out: Path, meta: dict) -> int:
    # the module's object built with line tables (the hash in its name covers the compiler
    # flags), the newest if several versions of the module are cached
    objs = [o for o in Path(meta["cache"]).glob(f"wp_{meta['module']}_*/*.o") if ".debug_line" in subprocess.run(
        ["objdump", "-h", str(o)], capture_output=True, text=True).stdout]
    if not objs:
        print(f"no object of {meta['module']} with line tables in {meta['cache']}", file=sys.stderr)
        return 1
    obj = max(objs, key=lambda o: o.stat().st_mtime)
    cpp = next(obj.parent.glob("*.cpp"))
    text = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(obj)], capture_output=True, text=True).stdout
    starts = {int(m.group(1), 16) for m in re.finditer(r"^\s+([0-9a-f]+):", text, re.M)}
    symbols = [int(m.group(1), 16) for m in re.finditer(r"^([0-9a-f]+) <", text, re.M)]
    costs = _anonymous_costs(out)
    # the kernel's code: addresses above every mapped object's (JIT memory). The lowest one
    # executed is the start of one of the object's functions; the right one is the offset at
    # which every executed address falls on an instruction boundary of the object.
    # (a window as wide as the object's code holding the most counted instructions: other
    # anonymous code, e.g. the interpreter's, lies elsewhere)
    span = max(starts) + 16
    cand = sorted(a for a in costs if a > 0x1000000)
    best, lo = (0, 0), 0
    for hi_i, a in enumerate(cand):
        while cand[lo] < a - span:
            lo += 1
        total_w = sum(costs[x] for x in cand[lo:hi_i + 1]) if hi_i - lo < 4096 else 0
        if total_w > best[0]:
            best = (total_w, cand[lo])
    jit = {a: costs[a] for a in cand if best[1] <= a < best[1] + span}
    if not jit:
        print("no anonymous (JIT) code was counted", file=sys.stderr)
        return 1
    lowest = min(jit)
    base = max((lowest - sym for sym in symbols), key=lambda b: sum(c for a, c in jit.items() if a - b in starts))
    offs = sorted(a - base for a in jit if a - base in starts)
    missed = sum(c for a, c in jit.items() if a - base not in starts)
    if missed:
        print(f"({100 * missed / sum(jit.values()):.1f} % of the counted instructions are not in {obj.name})")
    lines = subprocess.run(["addr2line", "-a", "-i", "-e", str(obj)] + [hex(x) for x in offs],
                           capture_output=True, text=True).stdout.splitlines()
    py_line: dict[int, int | None] = {}
    current = None
    for i, row in enumerate(cpp.read_text().splitlines(), 1):
        m = re.search(r"<L (\d+)>", row)
        if m:
            current = int(m.group(1))
        py_line[i] = current
    by_py: collections.Counter = collections.Counter()
    at = None
    frames: list[tuple[str, int]] = []

    def flush():
        if at is None:
            return
        inner = [n for f, n in frames if f.endswith(".cpp")]
        by_py[py_line.get(inner[0]) if inner else None] += jit[at + base]

    for row in lines:
        if row.startswith("0x"):
            flush()
            at, frames = int(row, 16), []
        elif ":" in row:
            f, n = row.rsplit(":", 1)
            m = re.match(r"(\d+)", n)
            frames.append((f, int(m.group(1)) if m else 0))
    flush()
    total = sum(by_py.values())
    src_file = Path(meta["source"])  # the kernel's module in the tree that ran
    src = src_file.read_text().splitlines()
    per = args.repeats * meta["n"]
    print(f"{args.scene} {args.stage} ({src_file}): {total / per:.0f} Ir per body and step "
          f"in the kernel's own code; by source line:")
    for n, c in by_py.most_common(args.top):
        text_line = src[n - 1].strip()[:90] if n else "(no line)"
        print(f"{100 * c / total:5.1f} %  {c / per:7.1f} Ir/body  L{n}: {text_line}")
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", choices=("packing", "brazilian"), default="packing")
    ap.add_argument("--preset", default=None)
    ap.add_argument("--n", type=int, default=1000, help="bodies of the packing")
    ap.add_argument("--stage", choices=tuple(KERNEL_OF), default="narrowphase")
    ap.add_argument("--kernel", default=None, help="which of the stage's kernels (default: its main one, "
                    "e.g. update_node_frames or finish_step for the integrate stage)")
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--inner", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--meta", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.inner:
        return _inner(args)
    for tool in ("valgrind", "callgrind_control", "addr2line", "objdump"):
        if shutil.which(tool) is None:
            print(f"{tool} not found (apt install valgrind binutils)", file=sys.stderr)
            return 2
    with tempfile.TemporaryDirectory() as tmp:
        out, meta = Path(tmp) / "callgrind.out", Path(tmp) / "meta"
        cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no", "--dump-instr=yes",
               f"--callgrind-out-file={out}", sys.executable, __file__, "--inner", "--meta", str(meta),
               "--scene", args.scene, "--n", str(args.n), "--stage", args.stage, "--steps", str(args.steps),
               "--repeats", str(args.repeats)] + (["--preset", args.preset] if args.preset else []) \
            + (["--kernel", args.kernel] if args.kernel else [])
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            print(res.stderr[-3000:], file=sys.stderr)
            return res.returncode
        import ast

        return _report(args, out, ast.literal_eval(meta.read_text()))


if __name__ == "__main__":
    raise SystemExit(main())
