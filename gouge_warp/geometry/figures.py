"""The pictures and numbers of docs/geometry.md: `python -m gouge_warp.geometry.figures docs/img`.

Writes grains.png (default grains with their subgrains, and what each descriptor does),
subgrains.png (cells, shared vertices and bonds; a concave outline), sample_<scene>.png for
each preset (seed 0), sample_shear_zoom.png, and prints the counts and generation times.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from .fourier import FourierDescriptors, grain_outline, polygon_area, shape_descriptors
from .presets import make_sample
from .sample import sample_summary, save_sample_png
from .subgrains import split_grain


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def grains_figure(path, seed: int = 0) -> None:
    plt = _plt()
    from matplotlib.collections import PolyCollection

    d50, d = 285e-6, 28.5e-6
    rng = np.random.default_rng(seed)
    fig, axes = plt.subplots(3, 5, figsize=(11, 8.0))
    desc = FourierDescriptors()
    for k, ax in enumerate(axes[:2].flat):
        xy = grain_outline(desc, rng, diameter=d50, spacing=d / 3)
        split = split_grain(xy, d, np.random.default_rng(k))
        shade = np.random.default_rng(k).uniform(0.72, 0.92, size=len(split.polygons))
        ax.add_collection(PolyCollection([p * 1e6 for p in split.polygons], facecolors=np.c_[shade, shade, shade],
                                         edgecolors="0.45", linewidths=0.3))
        ax.plot(*(np.vstack([xy, xy[:1]]) * 1e6).T, "k-", lw=1.0)
        s = shape_descriptors(xy)
        ax.set_title(f"E {s['elongation']:.2f}  C {s['circularity']:.2f}  X {s['convexity']:.2f}", fontsize=8)
    variants = [
        ("disc: all D_n = 0", FourierDescriptors.disc()),
        ("D_2 = 0.25 only", FourierDescriptors(d2=0.25, d3=0.0, d8=0.0)),
        ("D_3 = 0.12 (+ modes 4-7)", FourierDescriptors(d2=0.0, d3=0.12, d8=0.0, beta=-0.6)),
        ("D_8 = 0.05 (+ modes >= 9)", FourierDescriptors(d2=0.0, d3=0.0, d8=0.05, gamma=-2.0)),
        ("defaults", desc),
    ]
    for ax, (label, dsc) in zip(axes[2], variants):
        xy = grain_outline(dsc, np.random.default_rng(3), diameter=d50, spacing=d / 3)
        ax.fill(*(xy * 1e6).T, fc="0.82", ec="k", lw=1.0)
        s = shape_descriptors(xy)
        ax.set_title(f"{label}\nE {s['elongation']:.2f}  C {s['circularity']:.2f}  X {s['convexity']:.2f}",
                     fontsize=8)
    for ax in axes.flat:
        ax.set_aspect("equal")
        ax.set_xlim(-230, 230)
        ax.set_ylim(-230, 230)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(
        "Default Fourier grains (D50 = 285 um, subgrains d = 28.5 um); bottom row: one descriptor at a time.\n"
        "E elongation, C circularity, X convexity (fourier.shape_descriptors)", fontsize=9)
    fig.tight_layout(h_pad=2.0)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def comb_outline(d: float) -> np.ndarray:
    """A disc of radius 8 d with seven narrow slots (m): Voronoi cells straddling a slot come out
    in two parts. Used by the subgrain figure and the subgrain tests."""
    import shapely

    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    r = 8 * d
    shape = shapely.Polygon(np.column_stack([r * np.cos(t), r * np.sin(t)]))
    for k in range(-3, 4):
        shape = shape.difference(shapely.box((2.2 * k - 0.125) * d, -0.3 * r, (2.2 * k + 0.125) * d, r + d))
    xy = np.asarray(shape.exterior.coords)[:-1]
    keep = [0]
    for i in range(1, len(xy)):
        if np.hypot(*(xy[i] - xy[keep[-1]])) > 0.05 * d and np.hypot(*(xy[i] - xy[0])) > 0.05 * d:
            keep.append(i)
    xy = xy[keep]
    return xy if polygon_area(xy) > 0 else xy[::-1]


def subgrains_figure(path) -> None:
    plt = _plt()
    from matplotlib.collections import LineCollection, PolyCollection

    d = 10e-6
    grain = grain_outline(FourierDescriptors(), np.random.default_rng(5), diameter=120e-6, spacing=d / 3)
    comb = comb_outline(d)
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.6))
    for ax, xy, title in (
        (axes[0], grain, "default grain, d = D/12: cells, vertices (dots), bonds (red)"),
        (axes[1], comb, "concave outline: cells cut in two are split, slivers merged"),
    ):
        split = split_grain(xy, d, np.random.default_rng(1), lattice_noise=0.4 if xy is comb else 0.3)
        rng = np.random.default_rng(2)
        ax.add_collection(PolyCollection([p * 1e6 for p in split.polygons],
                                         facecolors=rng.uniform(0.55, 0.95, size=(len(split.polygons), 3)),
                                         edgecolors="k", linewidths=0.5))
        cent = np.array([p.mean(axis=0) for p in split.polygons]) * 1e6
        ax.add_collection(LineCollection([[cent[i], cent[j]] for i, j in split.bonds], colors="tab:red", linewidths=0.6))
        v = np.concatenate(split.polygons) * 1e6
        ax.plot(v[:, 0], v[:, 1], "k.", ms=1.5)
        ax.plot(*(np.vstack([xy, xy[:1]]) * 1e6).T, "k-", lw=1.2)
        st = split.stats
        ax.set_title(f"{title}\n{len(split.polygons)} subgrains, {len(split.bonds)} bonds, "
                     f"{st['n_multipart_cells']} multi-part cells, {st['n_slivers_merged']} slivers merged",
                     fontsize=8)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.set_xlabel("x (um)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(outdir: str = "docs/img") -> dict:
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    grains_figure(out / "grains.png")
    subgrains_figure(out / "subgrains.png")
    results = {}
    for scene in ("brazilian", "oedometer", "shear"):
        t0 = time.perf_counter()
        sample = make_sample(scene, 0)
        wall = time.perf_counter() - t0
        save_sample_png(sample, out / f"sample_{scene}.png")
        summ = sample_summary(sample)
        summ.pop("parameters", None)
        summ["wall_time_s"] = wall
        summ["timings"] = sample.info["timings"]
        results[scene] = summ
        print(f"{scene}: {sample.n_grains} grains, {sample.n_subgrains} subgrains, {sample.n_bonds} bonds, "
              f"solid fraction {sample.solid_fraction:.3f}, {wall:.1f} s")
        if scene == "shear":
            save_sample_png(sample, out / "sample_shear_zoom.png", xlim=(0.2e-3, 1.2e-3), ylim=(0.9e-3, 1.9e-3),
                            title="shear sample, close-up of the subgrain cells (seed 0)")
    print(json.dumps(results, indent=1, default=float))
    return results


if __name__ == "__main__":
    main(*sys.argv[1:])
