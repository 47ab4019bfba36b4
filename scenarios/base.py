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
from gouge_warp.provenance import code_commit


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

    def __init__(self, path: Path, columns: list[str], keep_rows: int | None = None):
        """keep_rows: reopen an existing file keeping its first keep_rows rows (a resumed run)."""
        self.path, self.columns = path, columns
        self.rows: list[list[float]] = []
        if keep_rows is not None:
            with open(path, newline="") as f:
                old = list(csv.reader(f))
            if old[0] != columns:
                raise ValueError(f"{path}: columns {old[0]} do not match the scene's {columns}")
            self.rows = [[float(v) for v in r] for r in old[1: keep_rows + 1]]
        self._f = open(path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(columns)
        for r in self.rows:
            self._w.writerow([f"{v:.10g}" for v in r])
        self._f.flush()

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

    # -- shared by the builds -------------------------------------------------------------------
    def finalize(self, builder, overlap_fraction: float = 0.2) -> None:
        """Finalize the scene's bodies into the Model (law and contact options from the config),
        refuse initial overlaps, and create the simulator, state, control and damage counter."""
        from gouge_warp.damage import DamageCounter
        from gouge_warp.laws import ContactLaw
        from gouge_warp.model import ContactOptions
        from gouge_warp.detection import check_initial_overlaps
        from gouge_warp.simulator import Simulator

        c = self.config
        self.law = ContactLaw(**c.law_dict())
        opts = ContactOptions(node_spacing=c["node_spacing"], skin=c["skin"], overlap_fraction=overlap_fraction)
        self.model = builder.finalize(self.law, device=self.device, precision=c["precision"], options=opts)
        overlaps = check_initial_overlaps(self.model)
        if overlaps:
            a, b, g = overlaps[0]
            raise ValueError(f"initial overlap of {-g:.3g} m between {a} and {b} ({len(overlaps)} overlapping pairs): "
                             f"the sample is not a valid starting packing")
        self.sim = Simulator(self.model, dt_safety=c["dt_safety"], check_interval=c["check_interval"])
        self.state, self.control = self.model.state(), self.model.control()
        self.damage = DamageCounter(self.model)

    def broken_bonds(self) -> int:
        return int(self.model.n_bonds - self.state.bond_intact.numpy()[: self.model.n_bonds].sum())

    def kinetic_energy(self) -> float:
        """Kinetic energy of the free bodies, J/m."""
        m = self.model
        qd = self.state.body_qd.numpy()
        dyn = m.body_kinematic_np == 0
        return 0.5 * float((m.body_mass_np[dyn] * (qd[dyn, 0] ** 2 + qd[dyn, 1] ** 2)).sum()
                           + (m.body_inertia_np[dyn] * qd[dyn, 2] ** 2).sum())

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
            scene=self.name, code_version=__version__, code_commit=code_commit(), device_resolved=self.device,
            device_description=device_description(self.device), warp_version=wp.__version__,
            python=platform.python_version(), host=platform.node(),
            units={p.name: p.unit for p in self.params()},
        )

    # -- persistence of the scene's host-side state (checkpoints) ---------------------------
    persist: tuple[str, ...] = ()  # attribute names saved in checkpoints (JSON-able or arrays)
    wall_time_before_s = 0.0  # wall time of the segments before a resume, s
    segments = 1  # invocations (run, then each resume) that made this run

    def checkpoint_extra(self) -> dict:
        out = {"wall_time_before_s": self._wall_time(), "segments": self.segments}
        for name in self.persist + ("steps",):
            v = getattr(self, name)
            if isinstance(v, tuple):
                v = [np.asarray(x).tolist() if isinstance(x, np.ndarray) else x for x in v]
            elif isinstance(v, np.ndarray):
                v = v.tolist()
            out[name] = v
        return out

    def restore_extra(self, extra: dict) -> None:
        for name in self.persist + ("steps", "wall_time_before_s", "segments"):
            if name in extra:
                setattr(self, name, extra[name])
        self.segments += 1

    def apply_controls(self) -> None:
        """Re-apply host-side controls after a restore (default: the checkpointed Control holds them)."""

    # -- the run loop ---------------------------------------------------------------------------
    def run(self, out: str | Path, progress: bool | None = None) -> dict:
        """Build, run to the end and write every product into the run folder ``out``."""
        out = Path(out)
        self._t_start = time.perf_counter()
        self._check_writers()
        self.build()  # any failure here leaves no folder behind
        created = not out.exists()
        out.mkdir(parents=True, exist_ok=True)
        self._preexisting = set() if created else {p.name for p in out.iterdir()}
        self.steps = 0
        try:
            self._open_products(out, resume=None)
        except BaseException:
            self._remove_own_files(out, created)
            raise
        return self._loop(out, progress, created)

    def _check_writers(self) -> None:
        """Fail before anything is built when a product's writer is missing (not after hours)."""
        if self.config["vtk"]:
            try:
                import pyvista  # noqa: F401
            except ImportError:
                raise ValueError("vtk = true needs pyvista, which is not installed: install it or set vtk=false "
                                 "(the HDF5 snapshots in run.h5 are written either way)") from None

    def _wall_time(self) -> float:
        """Wall time of the whole run so far, seconds: the earlier segments of a resumed run included."""
        return self.wall_time_before_s + time.perf_counter() - self._t_start

    def _remove_own_files(self, out: Path, created: bool) -> None:
        """Undo a run that failed before its first step: the folder, or what this run put in it."""
        if created:
            shutil.rmtree(out, ignore_errors=True)
            return
        for p in out.iterdir():
            if p.name not in self._preexisting:
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)

    def resume(self, out: Path, ckpt_path: Path, progress: bool | None = None) -> dict:
        from gouge_warp.io.checkpoint import load_checkpoint, restore

        self._t_start = time.perf_counter()
        self._check_writers()
        self.build()
        ckpt = load_checkpoint(ckpt_path)
        self.sim = type(self.sim)(self.model, dt=float(ckpt["dt"]), check_interval=self.sim.check_interval)
        extra = restore(self.model, self.state, self.control, ckpt)
        self.restore_extra(extra)
        self.apply_controls()
        self._open_products(out, resume=ckpt | {"extra": extra})
        self.log.info("resumed from %s at step %d", ckpt_path.name, int(ckpt["step"]))
        return self._loop(out, progress, created=False)  # a resumed run never removes files

    def _open_products(self, out: Path, resume: dict | None) -> None:
        from gouge_warp.io.checkpoint import CheckpointManager
        from gouge_warp.io.hdf5 import RunFile
        from gouge_warp.io.vtk import PvdCollection

        self.run_dir = out
        self._handler = logging.FileHandler(out / "run.log")
        self._handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        root = logging.getLogger("gouge_warp")
        root.addHandler(self._handler)
        root.setLevel(logging.INFO)
        rows = None
        if resume is None:
            write_json(out / "config.json", self.resolved_config())
            self.log.info("scene %s: %s", self.name, json.dumps(self.model.summary(), default=str))
            write_json(out / "series_units.json", dict(self.series_columns))
        else:
            rows = int(resume["extra"]["series_rows"])
        self.series = SeriesWriter(out / "series.csv", list(self.series_columns), keep_rows=rows)
        if resume is None:
            self.run_file = RunFile(out / "run.h5", self.resolved_config(), overwrite=True)
            self.run_file.write_model(self.model)
        else:
            self.run_file = RunFile.reopen(out / "run.h5", int(resume["step"]))
        self.pvd = PvdCollection(out) if self.config["vtk"] else None
        if resume is not None and self.pvd is not None:
            self.pvd.drop_after(float(resume["time"]))
        self.checkpoints = CheckpointManager(out, every_seconds=self.config["checkpoint_every_s"], keep=2)
        if resume is not None:
            self.checkpoints.mark(int(resume["step"]))
        self.records = len(self.series.rows)

    def _snapshot(self, out: Path) -> None:
        from gouge_warp.io.vtk import write_vtk_snapshot

        t = self.state.time
        dmg = self.damage.subgrain(self.state) if hasattr(self, "damage") else None
        if self.pvd is not None:
            files = write_vtk_snapshot(out, self.pvd.next_index, t, self.model, self.state, damage=dmg)
            self.pvd.add(t, files)
        self.run_file.write_snapshot(self.model, self.state, time=t, damage=dmg)

    def _checkpoint(self) -> None:
        self.run_file.write_events(self.state.breakage_events(), self.model, dt=self.sim.dt)
        self.run_file.flush()
        extra = self.checkpoint_extra() | {"series_rows": len(self.series.rows)}
        self.checkpoints.save(self.model, self.state, self.control, extra, dt=self.sim.dt)

    def _loop(self, out: Path, progress: bool | None, created: bool) -> dict:
        root = logging.getLogger("gouge_warp")
        first = self.steps == 0
        every = int(self.config["snapshot_every"])
        limit = self.config["max_wall_time_s"]
        max_steps = self.config.get("max_steps")
        try:
            from gouge_warp.io.progress import Progress

            bar = Progress(phase=self.name, disable=None if progress is None else not progress)
            if first and every:
                self._snapshot(out)
            while not self.done():
                n = self.next_chunk()
                self.sim.run(self.state, self.control, n)
                self.steps += n
                first = False
                row = self.record()
                self.series.append(row)
                self.records += 1
                self.run_file.append_series({k: (float(v), self.series_columns[k]) for k, v in row.items()
                                             if k in self.series_columns}, step=self.state.step, time=self.state.time)
                if every and self.records % every == 0:
                    self._snapshot(out)
                if self.checkpoints.due(self.state.step):
                    self._checkpoint()
                if limit is not None and time.perf_counter() - self._t_start >= limit and not self.done():
                    bar.close()
                    return self._stop(out, f"the wall-time limit (max_wall_time_s = {limit:g} s)")
                if max_steps is not None and self.steps >= max_steps and not self.done():
                    bar.close()
                    return self._stop(out, f"the step limit (max_steps = {max_steps})")
                fraction = self.progress_fraction()
                if fraction > 0:  # the ETA comes from the scene's own measure of progress
                    bar.set_total(int(self.steps / fraction))
                bar.update(n, info=self.progress_text())
            bar.close()
            if every:
                self._snapshot(out)
            self.wall_time_s = self._wall_time()
            summary = self.summary(self.series) | dict(steps=self.steps, wall_time_s=self.wall_time_s,
                                                        run_segments=self.segments,
                                                        device=device_description(self.device))
            self.run_file.write_events(self.state.breakage_events(), self.model, dt=self.sim.dt)
            self._checkpoint()
            self.run_file.close()
            self.series.close()
            self.plots(out, self.series)
            write_json(out / "summary.json", summary)
            self.log.info("finished: %s", json.dumps({k: _jsonable(v) for k, v in summary.items()}, default=str))
            return summary
        except BaseException:
            self.log.exception("run failed at step %d", self.steps)
            for closer in (self.series.close, self.run_file.close):
                try:
                    closer()
                except Exception:
                    pass
            if first and hasattr(self, "_preexisting"):
                root.removeHandler(self._handler)
                self._handler.close()
                self._remove_own_files(out, created)
            raise
        finally:
            root.removeHandler(self._handler)
            self._handler.close()

    def _stop(self, out: Path, why: str) -> dict:
        """End this invocation at a wall-time or step limit: checkpoint, flush, plot what there is."""
        self._checkpoint()
        self.run_file.close()
        self.series.close()
        try:  # the curves so far; a scene whose plots need a later phase simply has none yet
            self.plots(out, self.series)
        except Exception as exc:  # noqa: BLE001 - a plot must not lose the checkpoint just written
            self.log.warning("plots of the partial run failed: %s", exc)
        self.log.info("stopped at %s at step %d, t = %.6g s; "
                      "continue with: gouge-warp resume %s", why, self.state.step, self.state.time, out)
        return dict(stopped=True, steps=self.steps, time=self.state.time, wall_time_s=self._wall_time(),
                    run_segments=self.segments, resume_command=f"gouge-warp resume {out}")


# run control only: the physics is the saved one. The device may change (a run started on a CPU
# core goes on on a GPU, or back): it moves the result only by the order of the atomics.
RESUME_OVERRIDES = ("max_wall_time_s", "max_steps", "checkpoint_every_s", "device")


def resume_run(run_dir: Path, progress: bool | None = None, overrides: dict | None = None) -> int:
    """``gouge-warp resume DIR``: continue a run from its last good checkpoint."""
    from gouge_warp.cli import scene_class
    from gouge_warp.config import resolve
    from gouge_warp.io.checkpoint import latest_checkpoint

    if not (run_dir / "config.json").exists():
        raise ValueError(f"{run_dir} is not a run folder (no config.json)")
    if (run_dir / "summary.json").exists():
        print(f"{run_dir}: the run is already finished (summary.json exists); nothing to do")
        return 0
    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        raise ValueError(f"{run_dir} has no valid checkpoint to resume from; run it again with gouge-warp run")
    saved = json.loads((run_dir / "config.json").read_text())
    cls = scene_class(saved["scene"])
    names = {p.name for p in cls.params()}
    bad = sorted(set(overrides or {}) - set(RESUME_OVERRIDES))
    if bad:
        raise ValueError(f"resume can change only {', '.join(RESUME_OVERRIDES)}; not {', '.join(bad)}")
    cfg = resolve(cls.params(), {k: v for k, v in saved.items() if k in names}, None, overrides)
    cfg["preset"] = saved.get("preset")
    summary = cls(cfg).resume(run_dir, ckpt, progress)
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, dict)}, indent=1, default=str))
    return 0
