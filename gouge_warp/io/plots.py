"""PNG plots of scene curves and of bodies coloured by a field (matplotlib, Agg backend).

A figure costs about 0.2-0.5 s of one CPU core (a tiny Brazilian disc's four figures: 0.9 s,
more than its whole run on a GPU), so a batched cohort draws its members' figures in worker
processes while the batch goes on (:func:`deferred`); a single run draws them at once. Either
way the same function draws the same data, so the files are the same.
"""

from __future__ import annotations

import contextlib
import logging
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")
log = logging.getLogger(__name__)
_deferred: "DeferredPlots | None" = None  # the pool plots go to, inside `deferred()`


class DeferredPlots:
    """Figures drawn in ``workers`` spawned processes (spawned, not forked: the parent holds a
    CUDA context and Warp's threads), and what must wait for them (a run's summary.json, which
    marks the run finished, is written only once its figures exist)."""

    def __init__(self, workers: int | None = None):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if workers is None:
            workers = min(os.cpu_count() or 1, 8)
        if not (isinstance(workers, int) and workers >= 1):
            raise ValueError(f"plot workers must be an integer >= 1, got {workers!r}")
        self.executor = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
        self.jobs: list = []  # (path, future)
        self.after: list = []  # callbacks, in order, once every figure is drawn

    def submit(self, fn, path, *args, **kwargs) -> Path:
        # A spawned worker starts by importing the parent's main script (unless it is a package's
        # __main__), and a user's script that runs a cohort at its top level, unguarded by
        # `if __name__ == "__main__"`, would run the cohort again in every worker. The workers
        # start inside submit, so for that moment the main module is one without a file.
        import sys
        import types

        main = sys.modules["__main__"]
        sys.modules["__main__"] = types.ModuleType("__main__")
        try:
            self.jobs.append((Path(path), self.executor.submit(fn, path, *args, **kwargs)))
        finally:
            sys.modules["__main__"] = main
        return Path(path)

    def finish(self, cancel: bool = False) -> None:
        """Wait for every figure, then run the callbacks. A figure that fails is logged, and what
        waited on it is done all the same: the figures are derived from files that are complete,
        series.csv and run.h5."""
        try:
            for path, fut in self.jobs:
                if cancel:
                    fut.cancel()
                    continue
                try:
                    fut.result()
                except Exception as exc:  # noqa: BLE001 - one figure must not lose the others
                    log.warning("plot %s failed: %s", path, exc)
        finally:
            self.executor.shutdown(wait=True, cancel_futures=cancel)
        if not cancel:
            for callback in self.after:
                callback()


@contextlib.contextmanager
def deferred(workers: int | None = None):
    """Inside, plot_curves and plot_bodies send their figures to worker processes and return at
    once; ``then(callback)`` runs callback once they are drawn (at the end of the block). On
    leaving, it waits for every figure."""
    global _deferred
    import multiprocessing

    if _deferred is not None:  # (nested: the outer pool serves)
        yield _deferred
        return
    if multiprocessing.current_process().daemon:
        # a daemonic process (a Dask worker of a sweep) may not start processes: draw here
        yield None
        return
    pool = _deferred = DeferredPlots(workers)
    try:
        yield pool
    except BaseException:
        _deferred = None
        pool.finish(cancel=True)
        raise
    _deferred = None
    pool.finish()


def then(callback) -> None:
    """Run ``callback`` once the figures asked for so far exist: now, outside ``deferred()``."""
    if _deferred is None:
        callback()
    else:
        _deferred.after.append(callback)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(path: Path, x: np.ndarray, curves: dict[str, np.ndarray], xlabel: str, title: str = "",
                ylabel: str | None = None, markers: dict[str, tuple[float, float]] | None = None) -> Path:
    """Curves against x, all on one axis (one panel per curve when units differ is overkill here)."""
    args = (path, np.asarray(x), {k: np.asarray(v) for k, v in curves.items()}, xlabel, title, ylabel, markers)
    if _deferred is not None:
        return _deferred.submit(_draw_curves, *args)
    return _draw_curves(*args)


def _draw_curves(path, x, curves, xlabel, title, ylabel, markers) -> Path:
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
    polys = model.body_vertices_world(q)
    n = model.n_bodies
    mask = np.ones(n, bool) if mask is None else mask
    kin = model.body_kinematic_np != 0
    sel = [k for k in range(n) if mask[k] and not kin[k]]
    vals = np.full(len(sel), np.nan) if values is None else np.asarray(values, float)[sel]
    # (the polygons in um, as plain arrays: what a worker process needs, without the model)
    shown = [np.asarray(polys[k]) * 1e6 for k in sel]
    wall_polys = [np.asarray(polys[k]) * 1e6 for k in range(n) if kin[k]] if walls else None
    lines = [(np.asarray(segs) * 1e6, widths, colours) for segs, widths, colours in lines or []]
    args = (path, shown, wall_polys, vals, label, title, vmin, vmax, cmap, lines, values is not None)
    if _deferred is not None:
        return _deferred.submit(_draw_bodies, *args)
    return _draw_bodies(*args)


def _draw_bodies(path, shown, wall_polys, vals, label, title, vmin, vmax, cmap, lines, colorbar) -> Path:
    plt = _plt()
    from matplotlib.collections import LineCollection, PolyCollection

    fig, ax = plt.subplots(figsize=(6, 6), dpi=130)
    pc = PolyCollection(shown, array=np.ma.masked_invalid(vals), cmap=cmap, edgecolors="k", linewidths=0.15)
    pc.set_clim(vmin, vmax)
    pc.set_cmap(pc.cmap.with_extremes(bad="0.8"))
    ax.add_collection(pc)
    if wall_polys is not None:
        ax.add_collection(PolyCollection(wall_polys, facecolors="0.55", edgecolors="k", linewidths=0.3))
    for segs, widths, colours in lines:
        ax.add_collection(LineCollection(segs, linewidths=widths, colors=colours))
    allv = np.concatenate(shown) if shown else np.zeros((1, 2))
    pad = 0.05 * max(np.ptp(allv[:, 0]), np.ptp(allv[:, 1]), 1e-9)
    ax.set_xlim(allv[:, 0].min() - pad, allv[:, 0].max() + pad)
    ax.set_ylim(allv[:, 1].min() - pad, allv[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (um)")
    ax.set_ylabel("y (um)")
    if colorbar:
        fig.colorbar(pc, ax=ax, label=label, shrink=0.8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return Path(path)
