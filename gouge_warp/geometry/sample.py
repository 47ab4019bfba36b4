"""The Sample a scene is built from, its summary, a picture of it and a file format."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Sample", "load_sample_npz", "sample_summary", "save_sample_npz", "save_sample_png"]


@dataclass
class Sample:
    """Everything a scene needs to build its bodies (SI units, world coordinates).

    polygons: one (k, 2) float64 array per subgrain, CCW, simple, no repeated closing vertex,
        no two consecutive vertices closer than the vertex merge tolerance. Subgrains are
        grouped by grain. Neighbouring subgrains of a grain share their vertices exactly (to
        round-off; across a periodic seam, in the minimum image). Cells may be non-convex.
    grain_id: (n_subgrains,) int32, the grain of each subgrain (0..n_grains-1, non-decreasing).
    bonds: (n_bonds, 2) int32 subgrain index pairs, i < j, lexicographically sorted: pairs of
        subgrains of one grain sharing at least one edge.
    bond_length: (n_bonds,) float64, total shared edge length of each pair, m.
    grain_outlines: (k, 2) CCW outline of each grain, m (the union of its subgrains).
    domain: x0, x1, y0, y1 (m) of the region the grains live in, and periodic_x (bool); in a
        periodic sample every subgrain's centroid lies in [x0, x1).
    walls: named rigid wall polygons (CCW, m), e.g. "bottom_block", "top_block".
    solid_fraction: grain area / free area of the domain (walls and teeth excluded).
    info: preset name, resolved parameters, seed, timings, descriptor and clean-up statistics.
    """

    polygons: list[np.ndarray]
    grain_id: np.ndarray
    bonds: np.ndarray
    bond_length: np.ndarray
    grain_outlines: list[np.ndarray]
    domain: dict
    walls: dict[str, np.ndarray] = field(default_factory=dict)
    solid_fraction: float = 1.0
    info: dict = field(default_factory=dict)

    @property
    def n_grains(self) -> int:
        return len(self.grain_outlines)

    @property
    def n_subgrains(self) -> int:
        return len(self.polygons)

    @property
    def n_bonds(self) -> int:
        return int(len(self.bonds))


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def sample_summary(sample: Sample) -> dict:
    """Counts and key numbers of a sample (JSON-ready)."""
    n_vert = np.array([len(p) for p in sample.polygons])
    info = sample.info
    out = {
        "preset": info.get("preset"),
        "seed": info.get("seed"),
        "n_grains": sample.n_grains,
        "n_subgrains": sample.n_subgrains,
        "n_bonds": sample.n_bonds,
        "solid_fraction": float(sample.solid_fraction),
        "n_vertices": int(n_vert.sum()),
        "vertices_per_subgrain": {"mean": float(n_vert.mean()), "max": int(n_vert.max())},
        "n_nonconvex_subgrains": info.get("n_nonconvex_subgrains"),
        "domain": sample.domain,
        "walls": sorted(sample.walls),
        "generation_time_s": info.get("timings", {}).get("total"),
    }
    for key in ("layer", "grain_descriptors", "parameters"):
        if key in info:
            out[key] = info[key]
    return _jsonable(out)


def save_sample_png(
    sample: Sample,
    path,
    *,
    dpi: int = 150,
    title: str | None = None,
    xlim: tuple[float, float] | None = None,
    ylim: tuple[float, float] | None = None,
) -> None:
    """Picture of the sample: subgrains shaded per grain, grain outlines, walls, the domain.

    xlim, ylim: optional view window (m), e.g. for a close-up of the subgrain cells.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    dom = sample.domain
    width, height = dom["x1"] - dom["x0"], dom["y1"] - dom["y0"]
    lo = np.min([w.min(axis=0) for w in sample.walls.values()] + [np.array([dom["x0"], dom["y0"]])], axis=0)
    hi = np.max([w.max(axis=0) for w in sample.walls.values()] + [np.array([dom["x1"], dom["y1"]])], axis=0)
    pad = 0.04 * max(width, height)
    periodic = bool(dom.get("periodic_x"))
    if xlim is None:
        xlim = (dom["x0"] - 0.12 * width, dom["x1"] + 0.12 * width) if periodic else (lo[0] - pad, hi[0] + pad)
    if ylim is None:
        ylim = (lo[1] - pad, hi[1] + pad)
    aspect = (ylim[1] - ylim[0]) / (xlim[1] - xlim[0])
    fig_w = 7.0 if aspect <= 1.3 else 6.0
    fig, ax = plt.subplots(figsize=(fig_w, min(fig_w * aspect + 0.6, 11)))

    rng = np.random.default_rng(12345)  # colours only
    cmap = plt.get_cmap("tab20")
    grain_rgb = np.array([cmap(g % 20)[:3] for g in range(sample.n_grains)])
    shade = rng.uniform(0.75, 1.15, size=sample.n_subgrains)
    colours = np.clip(grain_rgb[sample.grain_id] * shade[:, None], 0, 1)
    shifts = [-width, 0.0, width] if periodic else [0.0]
    s_um = 1e3 if max(width, height) > 5e-4 else 1e6  # axis unit: mm or um
    unit = "mm" if s_um == 1e3 else "um"

    def sc(xy, dx=0.0):
        return (xy + [dx, 0.0]) * s_um

    zoom = (dom["x1"] - dom["x0"]) / (xlim[1] - xlim[0])
    lw = (0.15 if sample.n_subgrains > 2000 else 0.3) * max(1.0, min(zoom, 4.0))
    for dx in shifts:
        alpha = 1.0 if dx == 0 else 0.45
        ax.add_collection(
            PolyCollection([sc(p, dx) for p in sample.polygons], facecolors=colours, edgecolors="0.15",
                           linewidths=lw, alpha=alpha)
        )
        ax.add_collection(
            PolyCollection([sc(p, dx) for p in sample.grain_outlines], facecolors="none", edgecolors="k",
                           linewidths=2 * lw + 0.2, alpha=alpha)
        )
        for w in sample.walls.values():
            ax.add_collection(PolyCollection([sc(w, dx)], facecolors="0.65", edgecolors="0.2", linewidths=0.6,
                                             alpha=alpha))
    ax.plot(np.array([dom["x0"], dom["x1"], dom["x1"], dom["x0"], dom["x0"]]) * s_um,
            np.array([dom["y0"], dom["y0"], dom["y1"], dom["y1"], dom["y0"]]) * s_um,
            ls="--", lw=0.8, color="tab:red")
    ax.set_xlim(xlim[0] * s_um, xlim[1] * s_um)
    ax.set_ylim(ylim[0] * s_um, ylim[1] * s_um)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x ({unit})")
    ax.set_ylabel(f"y ({unit})")
    if title is None:
        title = (f"{sample.info.get('preset', 'sample')} (seed {sample.info.get('seed')}): "
                 f"{sample.n_grains} grains, {sample.n_subgrains} subgrains, {sample.n_bonds} bonds, "
                 f"solid fraction {sample.solid_fraction:.3f}")
    ax.set_title(title, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def save_sample_npz(sample: Sample, path) -> None:
    """Write a sample to one .npz file (polygons as a flat vertex array plus offsets)."""
    n_vert = np.array([len(p) for p in sample.polygons], dtype=np.int64)
    n_out = np.array([len(p) for p in sample.grain_outlines], dtype=np.int64)
    np.savez_compressed(
        path,
        vertices=np.concatenate(sample.polygons),
        vertex_offsets=np.concatenate([[0], np.cumsum(n_vert)]),
        grain_id=sample.grain_id,
        bonds=sample.bonds,
        bond_length=sample.bond_length,
        outline_vertices=np.concatenate(sample.grain_outlines),
        outline_offsets=np.concatenate([[0], np.cumsum(n_out)]),
        walls_json=json.dumps({k: v.tolist() for k, v in sample.walls.items()}),
        domain_json=json.dumps(_jsonable(sample.domain)),
        solid_fraction=sample.solid_fraction,
        info_json=json.dumps(_jsonable(sample.info)),
    )


def load_sample_npz(path) -> Sample:
    """Read a sample written by save_sample_npz."""
    with np.load(Path(path), allow_pickle=False) as z:
        v, off = z["vertices"], z["vertex_offsets"]
        ov, ooff = z["outline_vertices"], z["outline_offsets"]
        return Sample(
            polygons=[v[a:b].copy() for a, b in zip(off[:-1], off[1:])],
            grain_id=z["grain_id"].astype(np.int32),
            bonds=z["bonds"].astype(np.int32).reshape(-1, 2),
            bond_length=z["bond_length"].astype(np.float64),
            grain_outlines=[ov[a:b].copy() for a, b in zip(ooff[:-1], ooff[1:])],
            domain=json.loads(str(z["domain_json"])),
            walls={k: np.array(w, dtype=np.float64) for k, w in json.loads(str(z["walls_json"])).items()},
            solid_fraction=float(z["solid_fraction"]),
            info=json.loads(str(z["info_json"])),
        )
