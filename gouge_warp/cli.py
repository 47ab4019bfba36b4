"""Command line: ``gouge-warp run | resume | status | sample | sweep | merge``.

    gouge-warp run brazilian --out runs/b1 [--preset quick] [--config FILE] [--set k_n=4.2e15 ...]
    gouge-warp run brazilian --seeds 0..19 --out runs/cohort   (a cohort: one run per sample seed)
    gouge-warp run brazilian --seeds 0..19 --batch 20 --out runs/cohort   (the same, stepped as one batch)
    gouge-warp sample brazilian --seed 3 --out samples/b3
    gouge-warp sweep scenarios/studies/brazilian_cohesion.toml --out runs/cohesion
    gouge-warp merge scenarios/studies/brazilian_size_cohort.toml runs/c runs/c-more --out runs/c-all
    gouge-warp resume runs/b1
    gouge-warp status runs/b1   (finished, stopped, failed or running; how far; the newest checkpoint)
    gouge-warp status runs/c    (a sweep's or a cohort's folder: the state of each case)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def scene_class(name: str):
    from gouge_warp.scenarios import scene_class as registered

    return registered(name)


def _add_scene_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default=None, help="named parameter set of the scene (see --list-params)")
    p.add_argument("--config", default=None, help="TOML or JSON file of parameter values")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="override one parameter (repeatable), e.g. --set k_n=4.2e15")
    p.add_argument("--device", default=None, help="cpu | cuda | cuda:N | auto (default: the config's, auto)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _configure(cls, args):
    from gouge_warp.config import parse_set, read_config_file

    overrides = parse_set(args.sets)
    if args.device:
        overrides["device"] = args.device
    file_values = read_config_file(args.config) if args.config else None
    return cls.configure(args.preset, file_values, overrides)


def cmd_run(args) -> int:
    cls = scene_class(args.scene)
    if args.list_params:
        for p in cls.params():
            print(f"{p.name:22s} {str(p.default):>12s} {p.unit:8s} {p.range_text():22s} {p.doc}")
        print("presets:", ", ".join(f"{k}{' (default)' if k == cls.default_preset else ''}" for k in cls.presets))
        return 0
    if not args.out:
        raise ValueError("--out DIR is required")
    out = Path(args.out)
    if (out / "summary.json").exists() and not args.overwrite:
        raise ValueError(f"{out} already holds a finished run (summary.json); use --overwrite or another --out")
    if args.seeds is not None:
        return _run_cohort(cls, args, out)
    if args.workers is not None or args.batch is not None:
        raise ValueError("--workers and --batch go with --seeds (a cohort); a single run uses one process")
    from gouge_warp.scenarios.runner import run_scene

    cfg = _configure(cls, args)
    summary = run_scene(cls(cfg), out, progress=False if args.quiet else None)
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, dict)}, indent=1, default=str))
    print(f"run folder: {out}")
    return 0


def _run_cohort(cls, args, out: Path) -> int:
    """``run SCENE --seeds 0..19``: a cohort of realisations (scenarios/sweep.py run_cohort)."""
    from gouge_warp.config import parse_set, read_config_file
    from gouge_warp.scenarios.sweep import parse_seeds, run_cohort

    seeds = parse_seeds(args.seeds)
    base = dict(read_config_file(args.config) if args.config else {}) | parse_set(args.sets)
    cls.configure(args.preset, None, base | ({"device": args.device} if args.device else {}))  # fail early
    table = run_cohort(cls.name, seeds, out, base, preset=args.preset, device=args.device, quiet=args.quiet,
                       workers=args.workers, batch=args.batch)
    print(f"cohort of {len(seeds)}: members {table}, statistics {out / 'cohort_stats.csv'}")
    return _exit_code(table)


def _exit_code(table: Path) -> int:
    """1 when a case of a sweep's (or cohort's) table failed or was not run, else 0."""
    import csv

    with open(table) as f:
        return 1 if any(r["status"] != "ok" for r in csv.DictReader(f)) else 0


def cmd_resume(args) -> int:
    from gouge_warp.config import parse_set
    from gouge_warp.scenarios.runner import resume_run

    return resume_run(Path(args.run_dir), progress=False if args.quiet else None, overrides=parse_set(args.sets))


def cmd_status(args) -> int:
    from gouge_warp.scenarios.run_status import (describe, describe_sweep, format_status, format_sweep_status,
                                                 is_sweep_folder)

    for d in args.run_dirs:
        if is_sweep_folder(d):  # a sweep's or a cohort's folder: each case's state
            s = describe_sweep(d)
            print(json.dumps(s, indent=1, default=str) if args.json else format_sweep_status(s))
            continue
        s = describe(d)
        print(json.dumps(s, indent=1) if args.json else format_status(s))
    return 0


def cmd_sweep(args) -> int:
    from gouge_warp.scenarios.sweep import run_sweep

    table = run_sweep(Path(args.file), Path(args.out), device=args.device, quiet=args.quiet, preset=args.preset,
                      workers=args.workers, scheduler=args.scheduler, collect_only=args.collect_only,
                      batch=args.batch)
    return _exit_code(table)


def cmd_merge(args) -> int:
    from gouge_warp.scenarios.sweep_merge import merge

    table = merge(Path(args.file), [Path(s) for s in args.sources], Path(args.out))
    print(f"summary table: {table}")
    return 0


BATCH_HELP = ("cases stepped together as the worlds of one batch (one launch per stage for all; each member's results "
              "are those of its single run). Default: 1 on the CPU, on a GPU the cases shared evenly over the workers")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gouge-warp", description="2D DEM of breakable angular grains on Warp")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene into a run folder")
    r.add_argument("scene", help="brazilian | oedometer | shear")
    r.add_argument("--out", help="run folder to create")
    r.add_argument("--overwrite", action="store_true")
    r.add_argument("--list-params", action="store_true", help="print the scene's parameters and exit")
    r.add_argument("--seeds", default=None, metavar="SEEDS",
                   help="run a cohort of realisations, one per sample seed (e.g. 0..19 or 0,4,9): a member folder "
                   "each under --out, the members' table and cohort_stats.csv (mean, spread, standard error)")
    r.add_argument("--workers", type=int, default=None, help="with --seeds: local Dask worker processes (default: "
                   "one per GPU, or per CPU core; 0: one after the other here)")
    r.add_argument("--batch", type=int, default=None, metavar="N", help=BATCH_HELP)
    _add_scene_options(r)
    r.set_defaults(func=cmd_run)
    s = sub.add_parser("resume", help="continue a run from its last checkpoint")
    s.add_argument("run_dir")
    s.add_argument("--quiet", action="store_true")
    s.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                   help="change a run-control parameter for this segment: max_wall_time_s, max_steps, "
                        "checkpoint_every_s, device, or overlap_fraction (the overlap guard: a run stopped "
                        "on it goes on with a larger one; the physics stays the saved one)")
    s.set_defaults(func=cmd_resume)
    t = sub.add_parser("status", help="how far a run got: finished, stopped, failed or running, its last record "
                                              "(of a sweep or cohort folder: each case's state)")
    t.add_argument("run_dirs", nargs="+", metavar="run_dir")
    t.add_argument("--json", action="store_true", help="the same as JSON")
    t.set_defaults(func=cmd_status)
    w = sub.add_parser("sweep", help="run every case of a study file (TOML) and collect the summaries")
    w.add_argument("file")
    w.add_argument("--out", required=True)
    w.add_argument("--device", default=None)
    w.add_argument("--preset", default=None, help="run the study from this preset instead of the file's "
                   "(e.g. small, to try a study on the CPU)")
    w.add_argument("--quiet", action="store_true")
    w.add_argument("--workers", type=int, default=None, help="local Dask worker processes (default: one per GPU, "
                   "or per CPU core; 0: run the cases here, one after the other)")
    w.add_argument("--batch", type=int, default=None, metavar="N", help=BATCH_HELP)
    w.add_argument("--collect-only", action="store_true", help="run nothing: the table and plots of the cases "
                   "already finished in --out (a sweep stopped part-way), the others listed as 'not run'")
    w.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster (e.g. tcp://host:8786) instead of a local one")
    w.set_defaults(func=cmd_sweep)
    g = sub.add_parser("merge", help="one table and its plots from the tables of several sweeps of one study "
                       "(a cohort grown by later seeds); a case in two sources is refused")
    g.add_argument("file", help="the study file whose plot settings and varied parameters the merged table uses")
    g.add_argument("sources", nargs="+", metavar="source", help="a sweep's --out folder, or its summary.csv")
    g.add_argument("--out", required=True, help="folder for the merged products (may be one of the sources)")
    g.set_defaults(func=cmd_merge)
    try:
        from gouge_warp.geometry import cli_sample

        cli_sample.add_parser(sub)
    except ImportError:  # pragma: no cover - geometry always ships
        pass
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "sample":
            from gouge_warp.geometry import cli_sample

            return cli_sample.run(args)
        return args.func(args)
    except (ValueError, FileNotFoundError) as e:
        print(f"gouge-warp: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
