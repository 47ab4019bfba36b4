"""Speed against error: runs that trade accuracy for speed along one axis each, compared with a
converged reference run (float64, small dt safety factor, slow loading).

    python benchmarks/speed_vs_error.py --scene brazilian --preset tiny --device cpu
    python benchmarks/speed_vs_error.py --scene shear --preset small --device cuda

Axes: dt_safety, precision, loading rate (platen_velocity / shear_velocity), broadphase skin,
subgrain resolution (subgrain_size), contour node spacing (Brazilian: vertices only, d/2, d/4, d/8). Error metrics are on what users read: Brazilian strength,
Young's modulus, the stress-strain curve up to the reference's failure (relative L2), damage at
the reference's failure strain; shear peak and steady friction and final damage.

Writes benchmarks/results/speed_vs_error.json (records appended) and a Pareto plot PNG
(benchmarks/results/speed_vs_error_<scene>.png). Runs go to --work (kept, so a rerun reuses them).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import RESULTS, append_records, base_record  # noqa: E402

from gouge_warp.device import device_description, resolve_device  # noqa: E402
from gouge_warp.scenarios.runner import run_scene  # noqa: E402
from gouge_warp.scenarios.shear import ShearScene  # noqa: E402


def variants(scene: str) -> tuple[dict, list[tuple[str, str, dict]]]:
    """(reference overrides, [(name, axis, overrides)]) relative to the preset."""
    if scene == "brazilian":
        ref = dict(dt_safety=0.25, platen_velocity=0.1, precision="float64")
        fast = [
            ("default", "none", dict()),
            ("dt_safety=0.5", "dt_safety", dict(dt_safety=0.5, platen_velocity=0.1)),
            ("dt_safety=0.7", "dt_safety", dict(dt_safety=0.7, platen_velocity=0.1)),
            ("dt_safety=1.0", "dt_safety", dict(dt_safety=1.0, platen_velocity=0.1)),
            ("float32", "precision", dict(precision="float32", dt_safety=0.25, platen_velocity=0.1)),
            ("V1=0.25", "loading_rate", dict(platen_velocity=0.25, dt_safety=0.25)),
            ("V1=1.0", "loading_rate", dict(platen_velocity=1.0, dt_safety=0.25)),
            ("skin x3", "skin", dict(skin_factor=3.0, dt_safety=0.25, platen_velocity=0.1)),
            ("skin x0.3", "skin", dict(skin_factor=0.3, dt_safety=0.25, platen_velocity=0.1)),
            ("d x2", "resolution", dict(subgrain_factor=2.0, dt_safety=0.25, platen_velocity=0.1)),
            # contour nodes along the edges (default: vertices only), at the reference's dt and rate
            ("nodes d/2", "node_spacing", dict(node_factor=0.5, dt_safety=0.25, platen_velocity=0.1)),
            ("nodes d/4", "node_spacing", dict(node_factor=0.25, dt_safety=0.25, platen_velocity=0.1)),
            ("nodes d/8", "node_spacing", dict(node_factor=0.125, dt_safety=0.25, platen_velocity=0.1)),
        ]
        return ref, fast
    if scene == "shear":
        # One axis at a time away from the preset's defaults (dt_safety 0.7, V3 0.2 m/s, float64):
        # a shear run costs ~10 CPU minutes, the reference ~5x that, so the variants are not also
        # run at the reference's dt and velocity (the Brazilian ones are: a tiny disc is cheap).
        ref = dict(dt_safety=0.25, shear_velocity=0.1, precision="float64")
        fast = [
            ("default", "none", dict()),
            ("dt_safety=1.0", "dt_safety", dict(dt_safety=1.0)),
            ("float32", "precision", dict(precision="float32")),
            ("V3=0.5", "loading_rate", dict(shear_velocity=0.5)),
            ("V3=1.0", "loading_rate", dict(shear_velocity=1.0)),
            ("skin x3", "skin", dict(skin_factor=3.0)),
            ("d x2", "resolution", dict(subgrain_factor=2.0)),
            # how far a change that should not matter moves a 6-grain layer: the chaos floor
            ("dt_safety=0.69", "perturbation", dict(dt_safety=0.69)),
            ("V3=0.1", "loading_rate", dict(shear_velocity=0.1)),
        ]
        return ref, fast
    raise ValueError(f"scene must be brazilian or shear, got {scene!r}")


def resolve_overrides(cls, preset: str, device: str, over: dict) -> dict:
    over = dict(over)
    base = cls.configure(preset, None, {"device": device})
    if "skin_factor" in over:
        # the default skin is 0.1 x the median segment, about 0.1 x half a subgrain edge
        over["skin"] = 0.1 * over.pop("skin_factor") * 0.5 * base["subgrain_size"]
    if "node_factor" in over:
        over["node_spacing"] = base["subgrain_size"] * over.pop("node_factor")
    if "subgrain_factor" in over:
        over["subgrain_size"] = base["subgrain_size"] * over.pop("subgrain_factor")
    return over | {"device": device, "snapshot_every": 0}


def run_case(cls, preset: str, device: str, over: dict, out: Path) -> tuple[dict, Path]:
    cfg = cls.configure(preset, None, resolve_overrides(cls, preset, device, over))
    if not (out / "summary.json").exists():
        t0 = time.perf_counter()
        run_scene(cls(cfg), out, progress=False)
        print(f"  {out.name}: {time.perf_counter() - t0:.1f} s", flush=True)
    return json.loads((out / "summary.json").read_text()), out


def series(run: Path) -> dict[str, np.ndarray]:
    data = np.genfromtxt(run / "series.csv", delimiter=",", names=True)
    return {n: np.asarray(data[n], float) for n in data.dtype.names}


def rel(a, b) -> float:
    """|a - b| / |b|; NaN when either is missing (a summary stores NaN as null)."""
    if a is None or b is None or not b:
        return float("nan")
    return float(abs(a - b) / abs(b))


def brazilian_errors(ref_sum, ref_run, s, run) -> dict:
    rs, cs = series(ref_run), series(run)
    eps_f = ref_sum["first_failure_strain"]
    grid = np.linspace(0.05 * eps_f, eps_f, 200)
    r = np.interp(grid, rs["axial_strain"], rs["sigma_eq"])
    c = np.interp(grid, cs["axial_strain"], cs["sigma_eq"])
    d_ref = float(np.interp(eps_f, rs["axial_strain"], rs["damage"]))
    d_run = float(np.interp(eps_f, cs["axial_strain"], cs["damage"]))
    return dict(err_strength=rel(s["diametral_strength_pa"], ref_sum["diametral_strength_pa"]),
                err_young_modulus=rel(s["young_modulus_pa"], ref_sum["young_modulus_pa"]),
                err_curve_l2=float(np.linalg.norm(c - r) / np.linalg.norm(r)),
                err_damage_at_failure=abs(d_run - d_ref))


SHEAR_PHASE = ShearScene.PHASES.index("shear")  # the series' phase column


def shear_errors(ref_sum, ref_run, s, run) -> dict:
    rs, cs = series(ref_run), series(run)
    curve = {}
    for name in ("friction", "compaction"):
        # the shear phase; friction is NaN where the block lost contact
        r_on = (rs["phase"] == SHEAR_PHASE) & np.isfinite(rs[name])
        c_on = (cs["phase"] == SHEAR_PHASE) & np.isfinite(cs[name])
        d_end = min(rs["shear_displacement"][r_on].max(), cs["shear_displacement"][c_on].max())
        grid = np.linspace(0.02 * d_end, d_end, 200)
        r = np.interp(grid, rs["shear_displacement"][r_on], rs[name][r_on])
        c = np.interp(grid, cs["shear_displacement"][c_on], cs[name][c_on])
        curve[f"err_{name}_curve_l2"] = float(np.linalg.norm(c - r) / max(np.linalg.norm(r), 1e-300))
    return curve | dict(err_peak_friction=rel(s.get("peak_friction", np.nan), ref_sum.get("peak_friction", np.nan)),
                err_steady_friction=rel(s.get("steady_friction", np.nan), ref_sum.get("steady_friction", np.nan)),
                err_final_damage=abs(s.get("final_damage", np.nan) - ref_sum.get("final_damage", np.nan)))


def markdown_table(records: list[dict], ref_steps: int) -> str:
    """The table of docs/speed_vs_error.md: errors in % (damage: absolute difference)."""
    errs = [k for k in records[0] if k.startswith("err_")]
    head = ["variant", "axis", "steps", "step ratio", "wall time (s)", "speed-up (wall)"] + [
        k[4:].replace("_", " ") + ("" if "damage" in k else " %") for k in errs]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in records:
        cells = [r["variant"], r["axis"], str(r["steps"]), f"{ref_steps / r['steps']:.1f}", f"{r['wall_time_s']:.0f}",
                 f"{r['speedup_vs_reference']:.1f}"]
        cells += [f"{r[k]:.3f}" if "damage" in k else f"{100 * r[k]:.2f}" for k in errs]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def pareto_plot(records: list[dict], path: Path, scene: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = "err_strength" if scene == "brazilian" else "err_steady_friction"
    fig, ax = plt.subplots(figsize=(6, 4.5), dpi=120)
    for r in records:
        err = max(r[key], 1e-6)
        ax.loglog(r["speedup_vs_reference"], err, "o")
        ax.annotate(r["variant"], (r["speedup_vs_reference"], err), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    ax.set_xlabel("speed-up against the converged reference")
    ax.set_ylabel(f"relative error ({key[4:]})")
    ax.set_title(f"speed against error: {scene} ({records[0]['device']})", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scene", default="brazilian", choices=["brazilian", "shear"])
    p.add_argument("--preset", default=None, help="scene preset (default: tiny for brazilian, small for shear)")
    p.add_argument("--device", default="auto")
    p.add_argument("--work", default="runs/speed_vs_error")
    p.add_argument("--only", nargs="*", default=None, help="variant names to run (default: all)")
    p.add_argument("--no-save", action="store_true")
    p.add_argument("--runs-only", action="store_true",
                   help="only run the --only variants (no reference, no errors): to spread cases over processes; "
                        "a later full call reuses the runs in --work")
    a = p.parse_args(argv)
    from gouge_warp.cli import scene_class

    cls = scene_class(a.scene)
    preset = a.preset or ("tiny" if a.scene == "brazilian" else "small")
    device = resolve_device(a.device)
    work = Path(a.work) / f"{a.scene}-{preset}-{device.replace(':', '')}"
    ref_over, fast = variants(a.scene)
    if a.runs_only:
        for name, _, over in fast:
            if a.only is None or name in a.only:
                run_case(cls, preset, device, over, work / name.replace("=", "_").replace(" ", "_"))
        if a.only is not None and "reference" in a.only:
            run_case(cls, preset, device, ref_over, work / "reference")
        return 0
    ref_sum, ref_run = run_case(cls, preset, device, ref_over, work / "reference")
    errors = brazilian_errors if a.scene == "brazilian" else shear_errors
    records = []
    for name, axis, over in fast:
        if a.only and name not in a.only:
            continue
        s, run = run_case(cls, preset, device, over, work / name.replace("=", "_").replace(" ", "_"))
        rec = base_record("speed_vs_error", device_description(device)) | dict(
            scene=a.scene, preset=preset, variant=name, axis=axis, overrides=over, reference=ref_over,
            n_subgrains=s["n_subgrains"], steps=s["steps"], wall_time_s=s["wall_time_s"],
            reference_wall_time_s=ref_sum["wall_time_s"], speedup_vs_reference=ref_sum["wall_time_s"] / s["wall_time_s"],
            subgrain_steps_per_s=s["n_subgrains"] * s["steps"] / s["wall_time_s"],
            precision=over.get("precision", "float64")) | errors(ref_sum, ref_run, s, run)
        rec["reference_steps"] = ref_sum["steps"]
        # the code that made the runs (a rerun reuses runs in --work made by earlier commits)
        rec["run_commit"] = json.loads((run / "config.json").read_text()).get("code_commit")
        rec["reference_run_commit"] = json.loads((ref_run / "config.json").read_text()).get("code_commit")
        records.append(rec)
        print(json.dumps({k: v for k, v in rec.items() if k.startswith(("variant", "speedup", "err"))}), flush=True)
    if records:
        table = markdown_table(records, ref_sum["steps"])
        print(table)
    if not a.no_save and records:
        append_records("speed_vs_error", records)
        (RESULTS / f"speed_vs_error_{a.scene}.md").write_text(
            f"{records[0]['device']}; runs made by commits {sorted({str(r['run_commit']) for r in records})}, "
            f"reference by {records[0]['reference_run_commit']}: {ref_sum['steps']} steps in "
            f"{ref_sum['wall_time_s']:.0f} s\n\n" + table)
        pareto_plot(records, RESULTS / f"speed_vs_error_{a.scene}.png", a.scene)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
