"""Checkpoints: everything a step reads, in one HDF5 file per checkpoint, written atomically.

A checkpoint ``<run_dir>/checkpoints/ckpt_<step:09d>.h5`` holds:
- ``/state/<field>``: every State history field (State.arrays(): poses, velocities, forces,
  contact slots and bond flags, breakage log, broadphase grid, step counter and clock);
- ``/control/<field>``: the wall drives (Control.FIELDS: wall_velocity, wall_mode, wall_force,
  wall_mass, wall_damping, wall_follow_time, as Control's ``*_np`` host arrays);
- ``/packing/<table>``: the model's static tables (contours, bodies, bonds) and the polygons the
  builder was given, from which a resume rebuilds the model (docs/output.md, "Resuming on
  another machine");
- attributes: ``dt`` (s), ``step``, ``time`` (s), ``extra_json`` (the scene's own state: phase,
  servo integrator, random generator, ... as JSON), ``fingerprint_json`` (counts and hashes of
  the model), ``code_version``, ``device``, ``created``, ``sha256`` (a checksum over every
  dataset and the attributes above) and, written last, ``complete`` = 1.
Only numeric datasets and JSON strings are read back, never pickles, so a checkpoint from an
untrusted source cannot execute code. A file that is truncated, incomplete or fails its
checksum is refused; :func:`latest_checkpoint` skips it with a warning and falls back to the
previous one. Restoring into a model whose fingerprint differs raises CheckpointMismatchError.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import logging
import math
import re
import time as _time
import warnings
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..jsonable import numpy_default
from ..model import TABLES
from ..state import REQUIRED_HISTORY_FIELDS
from .atomic import atomic_path

FORMAT = "gouge-warp-checkpoint"
FORMAT_VERSION = 1
CHECKPOINT_DIR = "checkpoints"
_NAME = re.compile(r"^ckpt_(\d+)\.h5$")
_BIT_GENERATORS = ("PCG64", "PCG64DXSM", "Philox", "SFC64", "MT19937")
_log = logging.getLogger("gouge_warp.io.checkpoint")


class CheckpointError(ValueError):
    """A checkpoint file is unreadable, incomplete, corrupt or not a gouge-warp checkpoint."""


class CheckpointMismatchError(CheckpointError):
    """A checkpoint was written for a different model than the one it is restored into."""


# -- fingerprint --------------------------------------------------------------------------------
def _digest(*arrays) -> str:
    """SHA-256 of arrays in a canonical form (float64 / int64, C order, with their shapes)."""
    h = hashlib.sha256()
    for a in arrays:
        a = np.asarray(a)
        a = np.ascontiguousarray(a, dtype=np.float64 if a.dtype.kind == "f" else np.int64)
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def model_fingerprint(model) -> dict:
    """Counts and hashes that identify a model: a checkpoint only fits the model it came from.

    The hashes run over the Model's tables marked "geometry" and "bonds" (model.TABLES, in
    their declared order: checkpoints store these hashes)."""
    def tables(group):
        return [model.table(t.name) for t in TABLES if t.fingerprint == group]

    return dict(
        n_bodies=int(model.n_bodies), n_dynamic=int(model.n_dynamic), n_nodes=int(model.n_nodes),
        n_bonds=int(model.n_bonds), slots=int(model.slots), n_cells=int(model.n_cells),
        cell_capacity=int(model.cell_capacity), precision=str(model.precision), periodic=bool(model.periodic),
        period=float(model.period) if model.periodic else 0.0,
        geometry_sha256=_digest(*tables("geometry")),
        bonds_sha256=_digest(*tables("bonds")),
        law_sha256=hashlib.sha256(json.dumps(model.law.kernel_constants(), sort_keys=True).encode()).hexdigest(),
    )


# A model rebuilt on another machine (another numpy, another libm) may regenerate its sample
# with different last bits: its tables then differ from the checkpoint's by round-off only.
ROUND_OFF = 1e-9  # largest relative difference of a float table accepted as round-off


def round_off_difference(model, packing: Mapping) -> tuple[float | None, str]:
    """How far this model's fingerprinted tables are from those a checkpoint stored: the largest
    relative difference of a float table (each relative to its largest magnitude), or None with
    the reason when they are not the same up to round-off (an integer table differs, a shape
    differs, or the checkpoint does not hold the table: checkpoints written before 2026-12-17).
    Lengths (tables in m) are measured against the largest initial coordinate as well."""
    worst = 0.0
    # A length computed from world coordinates carries their round-off, not its own: a zero-gap
    # bond's reference gap is 1e-19 m of noise at mm coordinates. So lengths are measured
    # against the largest coordinate (or their own largest value, if larger).
    q0 = packing.get("q0")
    coordinate = float(np.abs(np.asarray(q0)[:, :2]).max(initial=0.0)) if q0 is not None and len(q0) else 0.0
    for t in TABLES:
        if t.fingerprint is None:
            continue
        if t.packing is None or t.packing not in packing:
            return None, (f"the checkpoint does not store {t.name}: it predates checkpoints that carry their "
                          f"model, so resume it where the sample regenerates bit for bit (the machine, or "
                          f"the same numpy, that wrote it)")
        a, b = np.asarray(model.table(t.name)), np.asarray(packing[t.packing])
        if a.shape != b.shape:
            return None, f"{t.name} has shape {b.shape} in the checkpoint, {a.shape} here"
        if a.dtype.kind != "f" or b.dtype.kind != "f":
            if not np.array_equal(a, b):
                return None, f"{t.name} differs ({int((a != b).sum())} entries)"
            continue
        scale = float(np.abs(b).max(initial=0.0))
        if t.unit == "m":
            scale = max(scale, coordinate)
        diff = float(np.abs(a - b).max(initial=0.0))
        rel = diff / scale if scale > 0 else (0.0 if diff == 0 else math.inf)
        if not rel <= ROUND_OFF:
            return None, f"{t.name} differs by {rel:.3g} of its largest value (round-off allows {ROUND_OFF:g})"
        worst = max(worst, rel)
    return worst, ""


def packing_from_run_file(path: str | Path, fingerprint: Mapping) -> dict[str, np.ndarray] | None:
    """The fingerprinted tables of the model that wrote a run file (its /model group), under
    their checkpoint packing names, for a checkpoint written before checkpoints carried them
    (2026-12-17): returned only when they hash to that checkpoint's fingerprint exactly, so
    they are its model's tables to the last bit; None when the file lacks one or they differ."""
    from gouge_warp.model import TABLES

    path = Path(path)
    if not path.exists():
        return None
    try:
        with h5py.File(path, "r") as f:
            if "model" not in f:
                return None
            g = f["model"]
            h5 = {t.name: g[t.h5][()] for t in TABLES if t.h5 and t.h5 in g}
    except (OSError, KeyError, ValueError) as e:  # an unreadable run file simply gives nothing
        warnings.warn(f"{path}: its model tables cannot be read ({type(e).__name__}: {e})", UserWarning, stacklevel=2)
        return None
    # the two fingerprinted tables run.h5 does not write, from the ones it does
    if "body_node_start" in h5:
        start = np.asarray(h5["body_node_start"], np.int64)
        h5["node_body"] = np.repeat(np.arange(len(start) - 1), np.diff(start))
    if "bond_body_b" in h5:
        h5["bond_partner"] = h5["bond_body_b"]
    tables = {}
    for group in ("geometry", "bonds"):
        names = [t.name for t in TABLES if t.fingerprint == group]
        if any(n not in h5 for n in names) or _digest(*(h5[n] for n in names)) != fingerprint.get(f"{group}_sha256"):
            return None
        tables |= {t.packing: h5[t.name] for t in TABLES if t.fingerprint == group}
    return tables


# the fingerprint's entries that describe the grid, not the physics (a model with another
# overlap guard has other cells and the same bodies, bonds and law)
GRID_KEYS = ("n_cells", "cell_capacity")


def check_fingerprint(model, ckpt: Mapping, source: str = "the checkpoint", round_off: bool = False,
                      new_grid: bool = False) -> None:
    """Raise CheckpointMismatchError naming every count or table that differs.

    round_off: accept a model whose geometry and bond tables differ from the checkpoint's by
    round-off only (a resume on another machine regenerates the sample with its own numpy),
    with a warning; the counts, the grid and the law must still match exactly.
    new_grid: the grid's counts may differ (GRID_KEYS): the state is restored without its grid."""
    mine, theirs = model_fingerprint(model), dict(ckpt["fingerprint"])
    if new_grid:
        for k in GRID_KEYS:
            mine.pop(k, None), theirs.pop(k, None)
    diff = [k for k in sorted(set(mine) | set(theirs)) if mine.get(k) != theirs.get(k)]
    why = ""
    if diff and round_off and set(diff) <= {"geometry_sha256", "bonds_sha256"}:
        rel, why = round_off_difference(model, ckpt.get("packing", {}))
        if rel is not None:
            warnings.warn(f"{source}: this model's tables differ from the checkpoint's by round-off only (at most "
                          f"{rel:.2g} relative): the sample regenerated with other last bits here (another numpy "
                          f"or machine). Continuing; from here the run may part from an uninterrupted one as two "
                          f"devices' runs do", UserWarning, stacklevel=2)
            return
    if diff:
        parts = [f"{k}: {theirs.get(k)!r} in the checkpoint, {mine.get(k)!r} in this model" for k in diff]
        raise CheckpointMismatchError(
            f"{source} was written for a different model ({'; '.join(parts)}"
            + (f"; not round-off: {why}" if why else "") + "). Resume with the same scene "
            f"configuration (seed, geometry, contact law, options) that produced it.")


# -- JSON state of the scene ----------------------------------------------------------------------
def to_json(value) -> str:
    """JSON text of the scene's extra state (numpy scalars and arrays become numbers and lists)."""
    try:
        return json.dumps(value, default=numpy_default, sort_keys=True)
    except TypeError as e:
        raise TypeError(f"checkpoint extra: {e}; store plain numbers, strings, lists and dicts") from None


def generator_state(rng: np.random.Generator) -> dict:
    """JSON-able state of a numpy random Generator (for a checkpoint's extra)."""
    return json.loads(to_json(rng.bit_generator.state))


def generator_from_state(state: Mapping) -> np.random.Generator:
    """A Generator continuing exactly where the one that gave ``generator_state`` stopped."""
    name = state.get("bit_generator")
    if name not in _BIT_GENERATORS:
        raise CheckpointError(f"unknown bit generator {name!r} (expected one of {_BIT_GENERATORS})")
    bitgen = getattr(np.random, name)()
    st = dict(state)
    if name == "MT19937":
        st["state"] = dict(st["state"], key=np.asarray(st["state"]["key"], dtype=np.uint32))
    bitgen.state = st
    return np.random.Generator(bitgen)


# -- writing ---------------------------------------------------------------------------------------
def _packing(model) -> dict[str, np.ndarray]:
    """The model tables a checkpoint carries for reference (model.TABLES marked packing)."""
    return {t.packing: model.table(t.name) for t in TABLES if t.packing}


_HASHED_ATTRS = ("format", "format_version", "step", "time", "dt", "extra_json", "fingerprint_json")


def _checksum(datasets: Mapping[str, np.ndarray], attrs: Mapping) -> str:
    h = hashlib.sha256()
    for name in sorted(datasets):
        a = np.ascontiguousarray(datasets[name])
        h.update(name.encode())
        h.update(a.dtype.str.encode())
        h.update(repr(a.shape).encode())
        h.update(a.tobytes())
    for key in _HASHED_ATTRS:
        h.update(f"{key}={attrs[key]!r};".encode())
    return h.hexdigest()


def save_checkpoint(path: str | Path, model, state, control, extra: Mapping | None = None, *, dt: float) -> Path:
    """Write a checkpoint of ``state`` and ``control`` to ``path`` atomically; return the path.

    dt: the simulator's time step, s. extra: the scene's own state as JSON-able values
    (phase, servo integrator, generator_state(rng), counters, ...).
    """
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive time step in s, got {dt!r}")
    arrays = state.arrays()
    datasets = {f"state/{k}": v for k, v in arrays.items()}
    datasets |= {f"control/{k}": v for k, v in control.host_arrays().items()}
    datasets |= {f"packing/{k}": np.asarray(v) for k, v in _packing(model).items()}
    attrs = dict(format=FORMAT, format_version=FORMAT_VERSION, step=int(arrays["step_index"][0]),
                 time=float(arrays["sim_time"][0]), dt=float(dt), extra_json=to_json(extra or {}),
                 fingerprint_json=json.dumps(model_fingerprint(model), sort_keys=True))
    checksum = _checksum(datasets, attrs)
    path = Path(path)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for name, data in datasets.items():
                big = data.nbytes > 65536
                f.create_dataset(name, data=data, **(dict(compression="gzip", compression_opts=1, shuffle=True)
                                                    if big else {}))
            for key, value in attrs.items():
                f.attrs[key] = value
            f.attrs["code_version"] = __version__
            f.attrs["device"] = str(model.device)
            f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            f.attrs["body_names_json"] = json.dumps(list(model.body_names))
            f.attrs["sha256"] = checksum
            f.attrs["complete"] = 1  # last: a file without it was not finished
    return path


# -- reading ---------------------------------------------------------------------------------------
def _read_datasets(f: h5py.File) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            if obj.dtype.kind not in "biuf":
                raise CheckpointError(f"dataset {name!r} has non-numeric type {obj.dtype}; refusing to read it")
            out[name] = obj[()]

    f.visititems(visit)
    return out


def _attr_str(f: h5py.File, key: str) -> str:
    v = f.attrs[key]
    return v.decode() if isinstance(v, bytes) else str(v)


def load_checkpoint(path: str | Path) -> dict:
    """Read and validate a checkpoint. Raises CheckpointError if it is unusable.

    Returns {state, control, packing (dicts of arrays), dt, step, time, extra, fingerprint,
    body_names, code_version, device, created, path}.
    """
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if "format" not in f.attrs or _attr_str(f, "format") != FORMAT:
                raise CheckpointError(f"{path} is not a gouge-warp checkpoint")
            if int(f.attrs.get("complete", 0)) != 1:
                raise CheckpointError(f"{path} is incomplete (its writer was interrupted)")
            version = int(f.attrs["format_version"])
            if version != FORMAT_VERSION:
                raise CheckpointError(f"{path} has checkpoint format {version}; this code reads {FORMAT_VERSION}")
            datasets = _read_datasets(f)
            attrs = dict(format=_attr_str(f, "format"), format_version=version, step=int(f.attrs["step"]),
                         time=float(f.attrs["time"]), dt=float(f.attrs["dt"]),
                         extra_json=_attr_str(f, "extra_json"), fingerprint_json=_attr_str(f, "fingerprint_json"))
            stored = _attr_str(f, "sha256")
            info = {k: _attr_str(f, k) for k in ("code_version", "device", "created", "body_names_json")}
    except CheckpointError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise CheckpointError(f"{path} cannot be read as a checkpoint ({type(e).__name__}: {e})") from None
    if _checksum(datasets, attrs) != stored:
        raise CheckpointError(f"{path} fails its checksum (the file is corrupt)")
    def group(prefix):
        return {k.split("/", 1)[1]: v for k, v in datasets.items() if k.startswith(prefix + "/")}

    return dict(
        state=group("state"), control=group("control"), packing=group("packing"),
        dt=attrs["dt"], step=attrs["step"], time=attrs["time"], extra=json.loads(attrs["extra_json"]),
        fingerprint=json.loads(attrs["fingerprint_json"]), body_names=json.loads(info["body_names_json"]),
        code_version=info["code_version"], device=info["device"], created=info["created"], path=path,
    )


def restore(model, state, control, ckpt: Mapping, round_off: bool = False, new_grid: bool = False) -> dict:
    """Put a loaded checkpoint back into ``state`` and ``control`` (in place); return its extra.

    The arrays are overwritten in place, so a Simulator that already stepped this state keeps
    working. Raises CheckpointMismatchError if the checkpoint belongs to another model (with
    ``round_off``, tables that differ by round-off only are accepted: check_fingerprint).
    ``new_grid``: the model's grid may differ from the checkpoint's (another overlap guard); it
    is built afresh at the first step (State.load_arrays).
    """
    check_fingerprint(model, ckpt, source=str(ckpt.get("path", "the checkpoint")), round_off=round_off,
                      new_grid=new_grid)
    missing = [k for k in REQUIRED_HISTORY_FIELDS if k not in ckpt["state"]]
    if missing:
        raise CheckpointError(f"checkpoint lacks state fields {missing}")
    state.load_arrays(ckpt["state"], new_grid=new_grid)
    try:
        control.load_host_arrays(ckpt["control"])
    except ValueError as e:
        raise CheckpointMismatchError(str(e)) from None
    return dict(ckpt["extra"])


# -- the run folder's checkpoints -------------------------------------------------------------------
def checkpoint_dir(run_dir: str | Path) -> Path:
    return Path(run_dir) / CHECKPOINT_DIR


def checkpoint_path(run_dir: str | Path, step: int) -> Path:
    """``<run_dir>/checkpoints/ckpt_<step:09d>.h5``."""
    return checkpoint_dir(run_dir) / f"ckpt_{int(step):09d}.h5"


def list_checkpoints(run_dir: str | Path) -> list[Path]:
    """Checkpoint files of a run, oldest first (by step; temporary files are ignored)."""
    folder = checkpoint_dir(run_dir)
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _NAME.match(p.name))]
    return [p for _, p in sorted(found)]


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The newest checkpoint of a run that validates, or None; broken ones are skipped with a warning."""
    for p in reversed(list_checkpoints(run_dir)):
        try:
            load_checkpoint(p)
            return p
        except CheckpointError as e:
            msg = f"skipping checkpoint {p.name}: {e}"
            _log.warning(msg)
            warnings.warn(msg, stacklevel=2)
    return None


def prune_checkpoints(run_dir: str | Path, keep: int = 2) -> list[Path]:
    """Delete all but the ``keep`` newest checkpoints; return the deleted paths."""
    old = list_checkpoints(run_dir)[:-keep] if keep > 0 else list_checkpoints(run_dir)
    for p in old:
        p.unlink(missing_ok=True)
    return old


class CheckpointManager:
    """Saves a run's checkpoints at a set interval and keeps the newest ``keep``.

    every_steps: steps between checkpoints (None: no step criterion).
    every_seconds: wall-clock seconds between checkpoints (None: no time criterion).
    A checkpoint is due when either interval has passed since the last one (or the start).
    """

    def __init__(self, run_dir: str | Path, every_steps: int | None = None, every_seconds: float | None = None,
                 keep: int = 2):
        if every_steps is not None and not (isinstance(every_steps, (int, np.integer)) and every_steps >= 1):
            raise ValueError(f"every_steps must be an integer >= 1 or None, got {every_steps!r}")
        if every_seconds is not None and not (math.isfinite(every_seconds) and every_seconds > 0):
            raise ValueError(f"every_seconds must be a positive wall time in s or None, got {every_seconds!r}")
        if not (isinstance(keep, (int, np.integer)) and keep >= 1):
            raise ValueError(f"keep must be an integer >= 1, got {keep!r}")
        self.run_dir = Path(run_dir)
        self.every_steps, self.every_seconds, self.keep = every_steps, every_seconds, int(keep)
        self._last_step: int | None = None
        self._last_wall = _time.monotonic()

    def due(self, step: int) -> bool:
        """Whether a checkpoint should be written at ``step``."""
        if self.every_steps is not None:
            ref = self._last_step if self._last_step is not None else 0
            if step - ref >= self.every_steps:
                return True
        return self.every_seconds is not None and _time.monotonic() - self._last_wall >= self.every_seconds

    def save(self, model, state, control, extra: Mapping | None = None, *, dt: float) -> Path:
        """Write a checkpoint at the state's step, prune older ones and restart the intervals."""
        step = int(np.array(state.step_index.numpy())[0])
        path = save_checkpoint(checkpoint_path(self.run_dir, step), model, state, control, extra, dt=dt)
        prune_checkpoints(self.run_dir, self.keep)
        self._last_step, self._last_wall = step, _time.monotonic()
        return path

    def mark(self, step: int) -> None:
        """Restart the intervals at ``step`` (after resuming from a checkpoint at that step)."""
        self._last_step, self._last_wall = int(step), _time.monotonic()

    def latest(self) -> Path | None:
        return latest_checkpoint(self.run_dir)
