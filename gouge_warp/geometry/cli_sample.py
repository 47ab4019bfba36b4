"""`gouge-warp sample {brazilian,oedometer,shear} --seed S --out DIR [--set key=value ...]`.

Writes DIR/sample.png (picture), DIR/sample.json (n_grains, n_subgrains, n_bonds,
solid_fraction and the resolved parameters) and DIR/sample.npz (the full sample, readable with
gouge_warp.geometry.sample.load_sample_npz).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..io.atomic import atomic_write_text
from .presets import SCENES, make_sample, scene_parameters
from .sample import sample_summary, save_sample_npz, save_sample_png

__all__ = ["add_parser", "parse_set", "run"]


def _value(text: str):
    low = text.strip().lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null", "default"):
        return None
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def parse_set(items: list[str]) -> dict:
    """["key=value", ...] -> {key: int | float | bool | None | str}."""
    out = {}
    for item in items or []:
        key, sep, val = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--set expects key=value, got {item!r}")
        out[key.strip()] = _value(val)
    return out


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `sample` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "sample",
        help="generate a scene's sample (grains, subgrains, bonds) and write PNG + JSON",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scene", choices=SCENES)
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--out", default=".", help="output folder (created if needed)")
    p.add_argument(
        "--set", dest="set", action="append", default=[], metavar="KEY=VALUE",
        help="preset parameter, SI units (repeatable), e.g. --set subgrain_size=5e-6",
    )
    p.add_argument("--list", action="store_true", help="print the scene's parameters and defaults, then exit")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    """Run the `sample` subcommand; returns the process exit code."""
    if getattr(args, "list", False):
        for k, v in scene_parameters(args.scene).items():
            print(f"{k} = {v}")
        return 0
    try:
        params = parse_set(args.set)
        if "seed" in params:
            raise ValueError("give the seed with --seed, not --set seed=...")
        sample = make_sample(args.scene, seed=args.seed, **params)
    except ValueError as err:
        print(f"gouge-warp sample: error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary = sample_summary(sample)
    atomic_write_text(out / "sample.json", json.dumps(summary, indent=2) + "\n")
    save_sample_png(sample, out / "sample.png")
    save_sample_npz(sample, out / "sample.npz")
    t = sample.info["timings"]["total"]
    print(
        f"{args.scene} seed {args.seed}: {sample.n_grains} grains, {sample.n_subgrains} subgrains, "
        f"{sample.n_bonds} bonds, solid fraction {sample.solid_fraction:.3f} ({t:.1f} s) -> {out}"
    )
    return 0
