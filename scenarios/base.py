"""Scene: what a scenario declares — parameters, presets, its bodies and walls, what it records
and the phases it goes through.

A scene subclass sets ``name``, ``scene_params``, ``presets``, ``observables`` (the series
columns: name, unit, function) and ``phases`` (scenarios.declare.Phase), and implements
``build(builder, sample)``, ``start()``, ``record_travel()``, ``measure()`` and ``done()``; the
products (``summary``, ``plots``) and the progress text are optional. The Runner
(scenarios/runner.py) does the rest: it finalizes the Model, gives the scene ``model``, ``sim``,
``state``, ``control``, ``damage``, ``sample``, ``steps`` and ``run_dir``, runs the chunks and
writes the run folder (scenarios/run_folder.py). docs/extending.md shows a scene of a page.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from gouge_warp.config import Config, Param, common_params, resolve
from gouge_warp.device import resolve_device

from .declare import Observable, Phase  # noqa: F401 - the names a scene module needs
from .run_folder import SeriesWriter


class Scene:
    """Base class of scenes (see the module docstring)."""

    name = "scene"
    progress_column: tuple[str, str] | None = None  # (series column, parameter it runs to)
    scene_params: list[Param] = []
    presets: dict[str, dict] = {}
    default_preset: str | None = None
    # scene-specific default overrides of the common parameters
    common_overrides: dict = {}
    observables: tuple[Observable, ...] = ()
    phases: tuple[Phase, ...] = ()
    # attribute names saved in checkpoints (JSON-able values, tuples or arrays); their names and
    # meaning are part of the checkpoint format: an old run must resume with new code
    persist: tuple[str, ...] = ()
    # largest overlap allowed before the guard trips, as a fraction of the smallest subgrain
    overlap_fraction = 0.2

    # -- configuration ------------------------------------------------------------------------------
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

    @classmethod
    def series_units(cls) -> dict[str, str]:
        """Series column -> unit (series_units.json)."""
        return {o.name: o.unit for o in cls.observables}

    def __init__(self, config: Config):
        self.config = config
        self.device = resolve_device(config["device"])
        self.log = logging.getLogger(f"gouge_warp.{self.name}")
        if self.phases:
            self.phase = self.phases[0].name

    # -- to implement ----------------------------------------------------------------------------------
    def make_sample(self):
        """The geometry Sample the scene is built from (None: the scene makes its bodies itself)."""
        return None

    def make_builder(self):
        """An empty ModelBuilder (a periodic scene passes its period)."""
        from gouge_warp.model import ModelBuilder

        return ModelBuilder()

    def build(self, builder, sample) -> None:  # pragma: no cover - abstract
        """Add the sample's bodies, the walls and the domain to ``builder``."""
        raise NotImplementedError

    def start(self) -> None:
        """After finalize: initial controls and the reference measures of the start."""

    def record_travel(self) -> tuple[float, float]:  # pragma: no cover - abstract
        """(travel m, speed m/s): a record every ``travel`` of a wall moving at ``speed``."""
        raise NotImplementedError

    def measure(self) -> None:
        """After each chunk: read the state into the scene's measures (the observables read them)."""

    def after_record(self) -> None:
        """After the row and the phase change: what the record triggers (damage maps)."""

    def done(self) -> bool:  # pragma: no cover - abstract
        raise NotImplementedError

    def summary(self, series: SeriesWriter) -> dict:
        return {}

    def plots(self, run_dir: Path, series: SeriesWriter) -> None:
        pass

    def progress_text(self) -> str:
        return ""

    def progress_fraction(self) -> float:
        return 0.0

    @classmethod
    def progress_target(cls, config: dict, series: Path) -> dict | None:
        """For `gouge-warp status` (nothing stepped): where the run in a folder ends, as far as
        its config and its records (``series``, its series.csv) tell: ``target`` (the value of
        ``progress_column``'s series column), ``of`` (what that is: the parameter's name, or "its
        end" when the records foretell another), ``sooner`` (whether something else may end the run
        before it) and ``note`` (what, "" for nothing). None for a scene without a progress column.
        By default the parameter it runs to."""
        if not cls.progress_column or not config.get(cls.progress_column[1]):
            return None
        return dict(target=float(config[cls.progress_column[1]]), of=cls.progress_column[1], sooner=False, note="")

    # -- phases ---------------------------------------------------------------------------------------
    def current_phase(self) -> Phase | None:
        return next((p for p in self.phases if p.name == self.phase), None) if self.phases else None

    def phase_index(self) -> int:
        """Position of the current phase in ``phases`` (the series' phase column)."""
        return [p.name for p in self.phases].index(self.phase)

    def phase_after(self, name: str) -> str:
        names = [p.name for p in self.phases]
        return names[names.index(name) + 1]

    def enter_phase(self, name: str) -> None:
        self.phase = name
        phase = self.current_phase()
        if phase.enter is not None:
            phase.enter(self)

    # -- measures shared by the scenes ----------------------------------------------------------------
    def broken_bonds(self) -> int:
        return int(self.model.n_bonds - self.state.bond_intact.numpy()[: self.model.n_bonds].sum())

    def kinetic_energy(self) -> float:
        """Kinetic energy of the free bodies, J/m."""
        m = self.model
        # the free bodies' index, masses and inertias, once per model (a record reads this: the
        # masks and their copies were a third of its cost for a tiny disc); the same arrays, so
        # the same sums, bit for bit
        free = getattr(self, "_free_bodies", None)
        if free is None or free[0] is not m:
            dyn = np.flatnonzero(m.body_kinematic_np == 0)
            free = self._free_bodies = (m, dyn, m.body_mass_np[dyn], m.body_inertia_np[dyn])
        _, dyn, mass, inertia = free
        qd = self.state.body_qd.numpy()[dyn]
        return 0.5 * float((mass * (qd[:, 0] ** 2 + qd[:, 1] ** 2)).sum() + (inertia * qd[:, 2] ** 2).sum())

    # -- checkpoints -------------------------------------------------------------------------------------
    def persisted(self) -> dict:
        """The ``persist`` attributes as checkpoint extra (tuples and arrays as lists)."""
        out = {}
        for name in self.persist:
            v = getattr(self, name)
            if isinstance(v, tuple):
                v = [np.asarray(x).tolist() if isinstance(x, np.ndarray) else x for x in v]
            elif isinstance(v, np.ndarray):
                v = v.tolist()
            out[name] = v
        return out

    def restore_persisted(self, extra: dict) -> None:
        for name in self.persist:
            if name in extra:
                setattr(self, name, extra[name])

    def apply_controls(self) -> None:
        """Re-apply host-side controls after a restore (default: the checkpointed Control holds them)."""
