"""Scene: what every scenario shares — build, run loop, run folder and products.

A scene subclass declares its parameters and presets, builds its Model (bodies, walls, bonds,
controls) and says, between chunks of steps, what to record and when to stop. The run loop
here does the rest: the run folder, the series, snapshots and checkpoints, progress and logs.

A scene never calls a kernel: it talks to the Simulator and reads host copies of the State.

Run folder (see docs/output.md): config.json, series.csv, series.h5 (HDF5), summary.json,
run.log, *.png, vtk/ (ParaView), checkpoints/. Nothing is created before the model is built
and the first step has run; a failure later leaves the log, the series so far and the last
good checkpoint.
"""

from __future__ import annotations

import csv
import json
import logging
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from gouge_warp import __version__
from gouge_warp.config import Config, Param, common_params, resolve
from gouge_warp.device import device_description, resolve_device
from gouge_warp.io.atomic import atomic_write_text


def _jsonable(v):
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


def write_json(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps({k: _jsonable(v) for k, v in data.items()}, indent=2, default=_jsonable) + "\n")


class SeriesWriter:
    """series.csv, appended one row per record and flushed (a crash keeps what was written)."""

    def __init__(self, path: Path, columns: list[str]):
        self.path, self.columns = path, columns
        self._f = open(path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(columns)
        self._f.flush()
        self.rows: list[list[float]] = []

    def append(self, row: dict) -> None:
        values = [row.get(c, float("nan")) for c in self.columns]
        self._w.writerow([f"{v:.10g}" if isinstance(v, float) else v for v in values])
        self._f.flush()
        self.rows.append(values)

    def close(self) -> None:
        self._f.close()

    def array(self, name: str) -> np.ndarray:
        j = self.columns.index(name)
        return np.array([r[j] for r in self.rows], dtype=float)


class Scene:
    """Base class of scenes. Subclasses set ``name``, ``scene_params``, ``presets``,
    ``series_columns`` (name -> unit) and implement build / record / done / summary / plots."""

    name = "scene"
    scene_params: list[Param] = []
    presets: dict[str, dict] = {}
    default_preset: str | None = None
    series_columns: dict[str, str] = {}
    # scene-specific default overrides of the common parameters
    common_overrides: dict = {}

    @classmethod
    def params(cls) -> list[Param]:
        own = {p.name: p for p in cls.scene_params}
        merged = []
        for p in common_params():
            if p.name in own:
                continue
            if p.name in cls.common_overrides:
                p = Param(**(p.__dict__ | {"default": cls.common_overrides[p.name]}))
            merged.append(p)
        return merged + list(cls.scene_params)

    @classmethod
    def configure(cls, preset: str | None = None, file_values: dict | None = None,
                  overrides: dict | None = None) -> Config:
        preset = preset or cls.default_preset
        if preset is not None and preset not in cls.presets:
            raise ValueError(f"unknown preset {preset!r} for scene {cls.name} (choose from {sorted(cls.presets)})")
        cfg = resolve(cls.params(), cls.presets.get(preset, {}), file_values, overrides)
        cfg["preset"] = preset
        return cfg

    def __init__(self, config: Config):
        self.config = config
        self.device = resolve_device(config["device"])
        self.log = logging.getLogger(f"gouge_warp.{self.name}")

    # -- to implement -------------------------------------------------------------------------
    def build(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def next_chunk(self) -> int:
        """Steps to run before the next record."""
        raise NotImplementedError

    def record(self) -> dict:
        """Called after each chunk: update controls, return one series row."""
        raise NotImplementedError

    def done(self) -> bool:
        raise NotImplementedError

    def summary(self, series: SeriesWriter) -> dict:
        raise NotImplementedError

    def plots(self, run_dir: Path, series: SeriesWriter) -> None:
        pass

    def progress_text(self) -> str:
        return ""

    def progress_fraction(self) -> float:
        return 0.0

    # -- the run loop ---------------------------------------------------------------------------
    def resolved_config(self) -> dict:
        import warp as wp

        return dict(self.config) | dict(
            scene=self.name, code_version=__version__, device_resolved=self.device,
            device_description=device_description(self.device), warp_version=wp.__version__,
            python=platform.python_version(), host=platform.node(),
            units={p.name: p.unit for p in self.params()},
        )

    def run(self, out: str | Path, progress: bool | None = None) -> dict:
        """Build, run to the end and write every product into the run folder ``out``."""
        out = Path(out)
        t_start = time.perf_counter()
        self.build()  # any failure here leaves no folder behind
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
        handler = logging.FileHandler(out / "run.log")
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        root = logging.getLogger("gouge_warp")
        root.addHandler(handler)
        root.setLevel(logging.INFO)
        series = None
        try:
            write_json(out / "config.json", self.resolved_config())
            self.log.info("scene %s: %s", self.name, json.dumps(self.model.summary(), default=str))
            series = SeriesWriter(out / "series.csv", list(self.series_columns))
            write_json(out / "series_units.json", dict(self.series_columns))
            bar = _Bar(self.name, progress)
            self.steps = 0
            first = True
            while not self.done():
                n = self.next_chunk()
                self.sim.run(self.state, self.control, n)
                self.steps += n
                first = False
                series.append(self.record())
                bar.update(self.progress_fraction(), self.progress_text(), self.steps)
            bar.close()
            self.wall_time_s = time.perf_counter() - t_start
            summary = self.summary(series) | dict(steps=self.steps, wall_time_s=self.wall_time_s,
                                                   device=device_description(self.device))
            write_json(out / "summary.json", summary)
            series.close()
            self.plots(out, series)
            self.log.info("finished: %s", json.dumps({k: _jsonable(v) for k, v in summary.items()}, default=str))
            return summary
        except BaseException:
            self.log.exception("run failed")
            if series is not None:
                series.close()
            if created and first:
                root.removeHandler(handler)
                handler.close()
                shutil.rmtree(out, ignore_errors=True)
            raise
        finally:
            root.removeHandler(handler)
            handler.close()


class _Bar:
    """tqdm progress bar over the scene's own progress fraction; silent off a terminal."""

    def __init__(self, name: str, enabled: bool | None):
        import sys

        from tqdm import tqdm

        if enabled is None:
            enabled = sys.stderr.isatty()
        self._bar = tqdm(total=1000, desc=name, disable=not enabled, unit="", bar_format=(
            "{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}] {postfix}"))
        self._t0 = time.perf_counter()
        self._done = 0

    def update(self, fraction: float, text: str, steps: int) -> None:
        target = int(1000 * min(max(fraction, 0.0), 1.0))
        if target > self._done:
            self._bar.update(target - self._done)
            self._done = target
        rate = steps / max(time.perf_counter() - self._t0, 1e-9)
        self._bar.set_postfix_str(f"{text}, {rate:.0f} steps/s", refresh=False)

    def close(self) -> None:
        self._bar.close()
