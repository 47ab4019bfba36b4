"""Runner: builds a scene and runs it to its end in a run folder.

It owns what every scene shares: the Model's finalization, the loop of chunks (each the steps of
one record interval, from the scene's record travel and speed in physical units), the phases,
the series records, snapshots (run.h5 and VTK), checkpoints, the ``max_wall_time_s`` and
``max_steps`` stops, the clean stop on Ctrl-C or SIGTERM (scenarios/interrupt.py), resume, the summary and the plots. The scene declares; the Runner calls it
between chunks and never the other way round. A scene never calls a kernel: it talks to the
Simulator and reads host copies of the State.

Per record, in this order: the phase's ``before_chunk``, the chunk of steps, ``scene.measure()``,
the row of observables, at most one phase change, ``scene.after_record()``.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

from gouge_warp import __version__
from gouge_warp.device import device_description
from gouge_warp.io.plots import then
from gouge_warp.jsonable import json_text
from gouge_warp.io.atomic import atomic_write_bytes
from gouge_warp.provenance import code_commit

from .interrupt import StopOnSignal, StopRequest
from .run_folder import RunFolder, refuse_if_busy
from .sample_file import load_sample_for, sample_bytes, sample_digest


def steps_per_record(travel: float, speed: float, dt: float) -> int:
    """Steps of one record interval: the time a wall moving at ``speed`` (m/s) takes to travel
    ``travel`` (m), in steps of ``dt`` (s), at least one."""
    return max(1, int(round(travel / (speed * dt))))


class Runner:
    """Runs ``scene`` (a configured Scene). progress: True / False shows / hides the bar, None
    shows it on terminals."""

    def __init__(self, scene, progress: bool | None = None):
        self.scene = scene
        self.progress = progress
        self.steps = 0  # steps of the whole run (earlier segments of a resumed run included)
        self.segments = 1  # invocations (run, then each resume) that made this run
        self.wall_time_before_s = 0.0  # wall time of the segments before a resume, s
        self._t_start = time.perf_counter()
        self._geometry_note = None  # where a resume's polygons came from, for run.log (build sets it)
        self._guard_note = None  # a resume's change of the overlap guard, for run.log (restore_from sets it)
        self._sample_note = None  # where the sample came from when sample_file names one (build sets it)
        self._sample_digest = None  # SHA-256 of the sample's bodies and bonds, for config.json
        self.stop_request = StopRequest()  # set by Ctrl-C or SIGTERM inside _loop (scenarios/interrupt.py)

    # -- build ------------------------------------------------------------------------------------
    def build(self, cell_capacity: int | None = None, geometry: dict | None = None) -> None:
        """Sample, bodies and walls, the finalized Model, its simulator, state and control, then the
        scene's start (controls, reference measures). Raises before any file exists.

        cell_capacity: the grid's segments per cell (None: from the sample); a resume passes its
        checkpoint's, whose grid it restores. geometry: the polygons a checkpoint stored (its
        input_vertices and input_vertex_start), which replace the regenerated ones."""
        from gouge_warp.damage import DamageCounter
        from gouge_warp.laws import ContactLaw
        from gouge_warp.model import ContactOptions
        from gouge_warp.detection import check_initial_overlaps
        from gouge_warp.simulator import Simulator

        scene, c = self.scene, self.scene.config
        scene.sample = self._make_sample(resuming=geometry is not None)
        self._sample_digest = sample_digest(scene.sample) if scene.sample is not None else None
        builder = scene.make_builder()
        scene.build(builder, scene.sample)
        if geometry is not None and "input_vertices" in geometry:
            # The run goes on with its own polygons whatever this machine regenerates (the
            # fingerprint check after the build then holds the model to the checkpoint's tables)
            moved = builder.use_vertices(geometry["input_vertices"], geometry["input_vertex_start"], tolerance=None)
            if moved > 0:
                self._geometry_note = (f"this machine regenerates the sample up to {moved:.3g} m away from the "
                                       f"checkpoint's polygons; the run goes on with the checkpoint's")
        elif geometry is not None:  # an older checkpoint's model, recovered from its run file
            n = builder.use_contour_nodes(geometry["node_local"], geometry["body_node_start"], geometry["q0"])
            self._geometry_note = (f"the polygons of {n} of {len(builder.bodies)} bodies taken from the run file's "
                                   f"model tables (the checkpoint predates stored polygons)")
        scene.law = ContactLaw(**c.law_dict())
        opts = ContactOptions(node_spacing=c["node_spacing"], skin=c["skin"], overlap_fraction=self._guard(),
                              cell_capacity=cell_capacity)
        scene.model = builder.finalize(scene.law, device=scene.device, precision=c["precision"], options=opts)
        overlaps = check_initial_overlaps(scene.model)
        if overlaps:
            a, b, g = overlaps[0]
            raise ValueError(f"initial overlap of {-g:.3g} m between {a} and {b} ({len(overlaps)} overlapping pairs): "
                             f"the sample is not a valid starting packing")
        scene.sim = Simulator(scene.model, dt_safety=c["dt_safety"], check_interval=c["check_interval"])
        scene.state, scene.control = scene.model.state(), scene.model.control()
        scene.damage = DamageCounter(scene.model)
        scene.steps = 0
        scene.start()
        scene.steps_per_record = steps_per_record(*scene.record_travel(), scene.sim.dt)

    def _make_sample(self, resuming: bool):
        """The scene's sample: from ``sample_file`` when the configuration names one (checked
        against the scene's geometry parameters, scenarios/sample_file.py), else generated from
        the seed. A resumed run whose sample file is gone regenerates it, with a note: the
        checkpoint's polygons replace the regenerated ones anyway."""
        scene = self.scene
        path = scene.config["sample_file"]
        if not path:
            return scene.make_sample()
        if resuming and not Path(path).expanduser().is_file():
            self._sample_note = (f"sample_file {path!r} is not here; the sample is regenerated from the seed "
                                 f"and the checkpoint's polygons replace it")
            return scene.make_sample()
        self._sample_note = f"built from sample_file {path!r}"
        return load_sample_for(scene, path)

    # -- run and resume -----------------------------------------------------------------------------
    def run(self, out: str | Path) -> dict:
        """Build, run to the end and write every product into the run folder ``out``."""
        self._t_start = time.perf_counter()
        self._check_writers()
        refuse_if_busy(out)  # (a folder in use is refused before the build, and again by claim)
        self.build()  # any failure here leaves no folder behind
        self.folder = RunFolder(out)
        self.folder.claim()
        self.steps = 0
        try:
            self._open_products(resume=None)
        except BaseException:
            self.folder.remove_own_files()
            raise
        return self._loop()

    def resume(self, out: str | Path, ckpt_path: Path) -> dict:
        """Continue the run in ``out`` from the checkpoint ``ckpt_path``."""
        scene = self.scene
        self._t_start = time.perf_counter()
        self._check_writers()
        self.folder = RunFolder(out)  # not claimed: a resumed run never removes files
        self.folder.lock()  # (before the build: a folder in use is refused at once)
        try:
            ckpt, extra = self.restore_from(out, ckpt_path)
            self._open_products(resume=ckpt | {"extra": extra})
        except BaseException:
            self.folder.release()
            raise
        # (the device goes into the line: a run may move between devices, and config.json keeps
        # the first segment's; run_status.log_segments reads it back per segment)
        scene.log.info("resumed from %s at step %d on %s", ckpt_path.name, int(ckpt["step"]),
                       device_description(scene.device))
        if self._geometry_note:
            scene.log.info(self._geometry_note)
        if self._sample_note:
            scene.log.info(self._sample_note)
        if self._guard_note:
            # config.json keeps the guard the run goes on with, so that a later resume keeps it
            # too (run.log says at which step it changed)
            scene.log.info(self._guard_note)
            saved = json.loads((self.folder.path / "config.json").read_text())
            self.folder.write_config(saved | {"overlap_fraction": self._guard()})
        return self._loop()

    def restore_from(self, out: str | Path, ckpt_path: Path) -> tuple[dict, dict]:
        """Build the scene of the run in ``out`` and put it in the state of the checkpoint
        ``ckpt_path`` (no products opened, nothing written): what resume continues from, and what
        benchmarks/stage_times.py --run times. Returns the checkpoint and its extra fields."""
        from gouge_warp.io.checkpoint import load_checkpoint, packing_from_run_file, restore

        scene = self.scene
        ckpt = load_checkpoint(ckpt_path)
        # Another machine's numpy may regenerate the sample with other last bits. So the model is
        # built from the polygons the checkpoint stored (where it has them), and keeps the
        # checkpoint's cell capacity, since the grid is restored with the state. What round-off
        # the finalize's own arithmetic leaves is accepted, with a warning (check_fingerprint).
        stored = ckpt["packing"]
        geometry = stored if "input_vertices" in stored and "input_vertex_start" in stored else None
        if geometry is None:
            # A checkpoint from before stored polygons: its model's tables, if the run file holds
            # them to the last bit (their hashes are the checkpoint's), stand in for them. The
            # rebuilt model must then match those tables up to round-off (check_fingerprint).
            recovered = packing_from_run_file(Path(out) / "run.h5", ckpt["fingerprint"])
            if recovered is not None:
                ckpt = ckpt | {"packing": stored | recovered}
                geometry = recovered
        # A resume that changed the overlap guard (RESUME_OVERRIDES) has another grid: the cells
        # are sized to cover the guard. It sizes its own cells and builds the grid afresh at its
        # first step; the guard changes no step it lets through, and a rebuild at another step
        # changes no force (tests/test_scenes.py), so the run goes on as it would have with this
        # guard from the start.
        saved_guard = self._saved_guard(out)
        new_guard = self._guard()
        new_grid = saved_guard != new_guard
        self.build(cell_capacity=None if new_grid else int(ckpt["fingerprint"]["cell_capacity"]), geometry=geometry)
        scene.sim = type(scene.sim)(scene.model, dt=float(ckpt["dt"]), check_interval=scene.sim.check_interval)
        extra = restore(scene.model, scene.state, scene.control, ckpt, round_off=True, new_grid=new_grid)
        if new_grid:
            self._guard_note = (f"overlap guard changed on resume: overlap_fraction {saved_guard:g} -> {new_guard:g} "
                                f"({scene.model.overlap_limit:.3g} m); the grid is built afresh")
        self.steps = extra.get("steps", self.steps)
        self.wall_time_before_s = extra.get("wall_time_before_s", self.wall_time_before_s)
        self.segments = extra.get("segments", self.segments) + 1
        scene.steps = self.steps
        scene.restore_persisted(extra)
        scene.apply_controls()
        return ckpt, extra

    # -- pieces -------------------------------------------------------------------------------------
    def _guard(self, configured: dict | None = None) -> float:
        """The overlap guard of a configuration (this scene's, unless given): its overlap_fraction,
        else the scene class's default."""
        value = (self.scene.config if configured is None else configured).get("overlap_fraction")
        return float(self.scene.overlap_fraction if value is None else value)

    def _saved_guard(self, out: str | Path) -> float:
        """The overlap guard the run in ``out`` ran with so far (its config.json's)."""
        return self._guard(json.loads((Path(out) / "config.json").read_text()))

    def _check_writers(self) -> None:
        """Fail before anything is built when a product's writer is missing (not after hours)."""
        if self.scene.config["vtk"]:
            try:
                import pyvista  # noqa: F401
            except ImportError:
                raise ValueError("vtk = true needs pyvista, which is not installed: install it or set vtk=false "
                                 "(the HDF5 snapshots in run.h5 are written either way)") from None

    def _wall_time(self) -> float:
        """Wall time of the whole run so far, seconds: the earlier segments of a resumed run included."""
        return self.wall_time_before_s + time.perf_counter() - self._t_start

    def resolved_config(self) -> dict:
        import warp as wp

        scene = self.scene
        return dict(scene.config) | dict(
            scene=scene.name, code_version=__version__, code_commit=code_commit(), device_resolved=scene.device,
            device_description=device_description(scene.device), warp_version=wp.__version__,
            sample_digest=self._sample_digest,
            python=platform.python_version(), host=platform.node(), libraries=_library_versions(),
            units={p.name: p.unit for p in scene.params()},
        )

    def _open_products(self, resume: dict | None) -> None:
        from gouge_warp.io.checkpoint import CheckpointManager
        from gouge_warp.io.vtk import PvdCollection

        scene, folder = self.scene, self.folder
        scene.run_dir = folder.path
        folder.open_log()
        rows = None
        if resume is None:
            folder.write_config(self.resolved_config())
            if scene.sample is not None:
                # (every run keeps the sample it started from: `--set sample_file=` this file
                # starts another machine's run from the same bodies, to the last bit)
                atomic_write_bytes(folder.path / "sample.npz", sample_bytes(scene.sample))
            scene.log.info("scene %s: %s", scene.name, json.dumps(scene.model.summary(), default=str))
            if self._sample_note:
                scene.log.info(self._sample_note)
            folder.write_series_units(scene.series_units())
        else:
            rows = int(resume["extra"]["series_rows"])
        folder.open_series([o.name for o in scene.observables], keep_rows=rows)
        if resume is None:
            folder.create_run_file(self.resolved_config(), scene.model)
        else:
            folder.reopen_run_file(int(resume["step"]))
        self.pvd = PvdCollection(folder.path) if scene.config["vtk"] else None
        if resume is not None and self.pvd is not None:
            self.pvd.drop_after(float(resume["time"]))
        self.checkpoints = CheckpointManager(folder.path, every_seconds=scene.config["checkpoint_every_s"], keep=2)
        if resume is not None:
            self.checkpoints.mark(int(resume["step"]))
        self.records = len(folder.series.rows)

    def _snapshot(self) -> None:
        from gouge_warp.io.vtk import write_vtk_snapshot

        scene = self.scene
        t = scene.state.time
        damage = scene.damage.subgrain(scene.state)
        if self.pvd is not None:
            files = write_vtk_snapshot(self.folder.path, self.pvd.next_index, t, scene.model, scene.state,
                                       damage=damage)
            self.pvd.add(t, files)
        self.folder.run_file.write_snapshot(scene.model, scene.state, time=t, damage=damage)

    def _checkpoint(self) -> None:
        scene, run_file = self.scene, self.folder.run_file
        run_file.write_events(scene.state.breakage_events(), scene.model, dt=scene.sim.dt)
        run_file.flush()
        extra = scene.persisted() | {"steps": self.steps, "wall_time_before_s": self._wall_time(),
                                     "segments": self.segments, "series_rows": len(self.folder.series.rows)}
        self.checkpoints.save(scene.model, scene.state, scene.control, extra, dt=scene.sim.dt)

    def _record(self) -> dict:
        """Measure, the row of observables, the phase change, what the scene does after."""
        scene = self.scene
        scene.measure()
        row = {o.name: o.value(scene) for o in scene.observables}
        phase = scene.current_phase()
        if phase is not None and phase.ends is not None and phase.ends(scene):
            scene.enter_phase(phase.next or scene.phase_after(phase.name))
        scene.after_record()
        return row

    def _loop(self) -> dict:
        """The chunks of the run to its end (or a stop): the scene's Simulator steps each one."""
        scene = self.scene
        try:
            with StopOnSignal(self.stop_request):
                self._begin()
                while True:
                    n = self._next_chunk()
                    if n is None:
                        return self._end()
                    scene.sim.run(scene.state, scene.control, n)
                    result = self._after_chunk(n)
                    if result is not None:
                        return result
        except BaseException:
            self._failed()
            raise
        finally:
            self.folder.release()

    # The loop's pieces, in the order _loop calls them. A batched cohort (scenarios/batch_run.py)
    # calls the same pieces for every world, stepping all worlds' chunks in shared launches.
    def _begin(self) -> None:
        from gouge_warp.io.progress import Progress

        scene = self.scene
        self._units = scene.series_units()
        self._first = self.steps == 0
        self._every = int(scene.config["snapshot_every"])
        self._limit = scene.config["max_wall_time_s"]
        self._max_steps = scene.config.get("max_steps")
        self._bar = Progress(phase=scene.name, disable=None if self.progress is None else not self.progress)
        if self._first and self._every:
            self._snapshot()

    def _next_chunk(self) -> int | None:
        """The steps of the next chunk (the phase's before_chunk done), None when the scene is done."""
        scene = self.scene
        if scene.done():
            return None
        phase = scene.current_phase()
        if phase is not None and phase.before_chunk is not None:
            phase.before_chunk(scene)
        return scene.steps_per_record

    def _after_chunk(self, n: int) -> dict | None:
        """After a chunk of n steps: the record, snapshot, checkpoint and the stops (their result)."""
        scene, folder = self.scene, self.folder
        self.steps += n
        scene.steps = self.steps
        self._first = False
        row = self._record()
        folder.series.append(row)
        self.records += 1
        folder.run_file.append_series({k: (float(v), self._units[k]) for k, v in row.items()},
                                      step=scene.state.step, time=scene.state.time)
        if self._every and self.records % self._every == 0:
            self._snapshot()
        if self.checkpoints.due(scene.state.step):
            self._checkpoint()
        if self.stop_request.requested and not scene.done():
            self._bar.close()
            return self._stop(self.stop_request.reason())
        limit, max_steps = self._limit, self._max_steps
        if limit is not None and time.perf_counter() - self._t_start >= limit and not scene.done():
            self._bar.close()
            return self._stop(f"the wall-time limit (max_wall_time_s = {limit:g} s)")
        if max_steps is not None and self.steps >= max_steps and not scene.done():
            self._bar.close()
            return self._stop(f"the step limit (max_steps = {max_steps})")
        fraction = scene.progress_fraction()
        if fraction > 0:  # the ETA comes from the scene's own measure of progress
            self._bar.set_total(int(self.steps / fraction))
        self._bar.update(n, info=scene.progress_text())
        return None

    def _end(self) -> dict:
        self._bar.close()
        if self._every:
            self._snapshot()
        return self._finish()

    def _failed(self) -> None:
        scene, folder = self.scene, self.folder
        scene.log.exception("run failed at step %d", self.steps)
        folder.close(quiet=True)
        if getattr(self, "_first", True):
            folder.remove_own_files()

    def _finish(self) -> dict:
        scene, folder = self.scene, self.folder
        summary = scene.summary(folder.series) | dict(steps=self.steps, wall_time_s=self._wall_time(),
                                                      run_segments=self.segments,
                                                      device=device_description(scene.device))
        folder.run_file.write_events(scene.state.breakage_events(), scene.model, dt=scene.sim.dt)
        self._checkpoint()
        folder.close()
        scene.plots(folder.path, folder.series)
        # summary.json marks the run finished: it comes once the figures exist (in a batched
        # cohort they are drawn in worker processes meanwhile: gouge_warp.io.plots.deferred)
        then(lambda: folder.write_summary(summary))
        scene.log.info("finished: %s", json_text(summary, indent=None))
        return summary

    def _stop(self, why: str) -> dict:
        """End this invocation at a wall-time or step limit: checkpoint, flush, plot what there is."""
        scene, folder = self.scene, self.folder
        self._checkpoint()
        folder.close()
        try:  # the curves so far; a scene whose plots need a later phase simply has none yet
            scene.plots(folder.path, folder.series)
        except Exception as exc:  # noqa: BLE001 - a plot must not lose the checkpoint just written
            scene.log.warning("plots of the partial run failed: %s", exc)
        scene.log.info("stopped at %s at step %d, t = %.6g s; "
                       "continue with: gouge-warp resume %s", why, scene.state.step, scene.state.time, folder.path)
        return dict(stopped=True, steps=self.steps, time=scene.state.time, wall_time_s=self._wall_time(),
                    run_segments=self.segments, resume_command=f"gouge-warp resume {folder.path}")


def run_scene(scene, out: str | Path, progress: bool | None = None) -> dict:
    """Build ``scene`` and run it to its end in the run folder ``out``; returns the summary."""
    return Runner(scene, progress).run(out)


# run control only: the physics is the saved one. The device may change (a run started on a CPU
# core goes on on a GPU, or back): it moves the result only by the order of the atomics. The
# overlap guard may change too: it stops a run and sizes the grid, but changes no step it lets
# through (tests/test_scenes.py), so a run stopped on it can go on with a larger one.
RESUME_OVERRIDES = ("max_wall_time_s", "max_steps", "checkpoint_every_s", "device", "overlap_fraction")


def _library_versions() -> dict:
    """The versions of the libraries that make a scene's sample (a seed gives another sample
    under another numpy or scipy: the small shear preset made on a GPU machine, Python 3.12,
    placed its subgrains up to 5.4e-7 m from this machine's, 2026-12-22)."""
    import numpy
    import scipy
    import shapely

    return dict(numpy=numpy.__version__, scipy=scipy.__version__, shapely=shapely.__version__)


def scene_from_folder(run_dir: Path, overrides: dict | None = None):
    """The scene of the run folder ``run_dir`` as its config.json resolved it (its preset too),
    with ``overrides`` (name: value) on top; not built."""
    from gouge_warp.config import resolve

    from . import scene_class

    saved = json.loads((Path(run_dir) / "config.json").read_text())
    cls = scene_class(saved["scene"])
    names = {p.name for p in cls.params()}
    cfg = resolve(cls.params(), {k: v for k, v in saved.items() if k in names}, None, overrides)
    cfg["preset"] = saved.get("preset")
    return cls(cfg)


def resume_run(run_dir: Path, progress: bool | None = None, overrides: dict | None = None) -> int:
    """``gouge-warp resume DIR``: continue a run from its last good checkpoint."""
    from gouge_warp.io.checkpoint import latest_checkpoint

    run_dir = Path(run_dir)
    if not (run_dir / "config.json").exists():
        raise ValueError(f"{run_dir} is not a run folder (no config.json)")
    if (run_dir / "summary.json").exists():
        print(f"{run_dir}: the run is already finished (summary.json exists); nothing to do")
        return 0
    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        raise ValueError(f"{run_dir} has no valid checkpoint to resume from; run it again with gouge-warp run")
    bad = sorted(set(overrides or {}) - set(RESUME_OVERRIDES))
    if bad:
        raise ValueError(f"resume can change only {', '.join(RESUME_OVERRIDES)}; not {', '.join(bad)}")
    summary = Runner(scene_from_folder(run_dir, overrides), progress).resume(run_dir, ckpt)
    print(json.dumps({k: v for k, v in summary.items() if not isinstance(v, dict)}, indent=1, default=str))
    return 0
