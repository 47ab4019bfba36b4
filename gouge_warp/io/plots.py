"""PNG plots of scene curves and of bodies coloured by a field (matplotlib, Agg backend)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(path: Path, x: np.ndarray, curves: dict[str, np.ndarray], xlabel: str, title: str = "",
                ylabel: str | None = None, markers: dict[str, tuple[float, float]] | None = None) -> Path:
    """One panel per curve when units differ is overkill here: all curves on one axis."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for label, y in curves.items():
        ax.plot(x, y, label=label, lw=1.4)
    for label, (mx, my) in (markers or {}).items():
        ax.plot([mx], [my], "o", label=label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel or (next(iter(curves)) if len(curves) == 1 else ""))
    if title:
        ax.set_title(title)
    if len(curves) > 1 or markers:
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)


def plot_bodies(path: Path, model, q: np.ndarray, values: np.ndarray | None, label: str, title: str = "",
                mask: np.ndarray | None = None, vmin: float | None = None, vmax: float | None = None,
                cmap: str = "viridis", walls: bool = True, lines: list | None = None) -> Path:
    """Bodies at poses q (n_bodies, 3) as polygons coloured by ``values`` (one per body; NaN grey).

    lines: optional [(segments (k, 2, 2) in m, widths (k,), colours (k,))] drawn on top, e.g.
    a force-chain network.
    """
    plt = _plt()
    from matplotlib.collections import LineCollection, PolyCollection

    polys = model.body_vertices_world(q)
    n = model.n_bodies
    mask = np.ones(n, bool) if mask is None else mask
    kin = model.body_kinematic_np != 0
    fig, ax = plt.subplots(figsize=(6, 6), dpi=130)
    sel = [k for k in range(n) if mask[k] and not kin[k]]
    vals = np.full(len(sel), np.nan) if values is None else np.asarray(values, float)[sel]
    pc = PolyCollection([polys[k] * 1e6 for k in sel], array=np.ma.masked_invalid(vals), cmap=cmap,
                        edgecolors="k", linewidths=0.15)
    pc.set_clim(vmin, vmax)
    pc.set_cmap(pc.cmap.with_extremes(bad="0.8"))
    ax.add_collection(pc)
    if walls:
        wall_polys = [polys[k] * 1e6 for k in range(n) if kin[k]]
        ax.add_collection(PolyCollection(wall_polys, facecolors="0.55", edgecolors="k", linewidths=0.3))
    for segs, widths, colours in lines or []:
        ax.add_collection(LineCollection(np.asarray(segs) * 1e6, linewidths=widths, colors=colours))
    allv = np.concatenate([polys[k] for k in sel]) * 1e6 if sel else np.zeros((1, 2))
    pad = 0.05 * max(np.ptp(allv[:, 0]), np.ptp(allv[:, 1]), 1e-9)
    ax.set_xlim(allv[:, 0].min() - pad, allv[:, 0].max() + pad)
    ax.set_ylim(allv[:, 1].min() - pad, allv[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    if values is not None:
        fig.colorbar(pc, ax=ax, label=label, shrink=0.8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
