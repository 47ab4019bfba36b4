"""The run file ``run.h5``: macroscopic series, state snapshots, breakage log and configuration.

The layout follows H5MD 1.1 (``/h5md``, ``/parameters``, ``/observables``, ``/particles``,
``/connectivity``); docs/output.md lists every dataset with its unit. A time-dependent element
is a group holding three extendable datasets of equal length: ``step`` (int64), ``time``
(float64, s) and ``value`` (first axis = sample), with the unit as the string attribute
``unit`` of ``value`` ("1" for dimensionless numbers). Static model tables live in ``/model``
and the breakage log in ``/events/breakage``.

Series rows are buffered in memory and written every ``flush_every`` rows, at each snapshot
and on :meth:`RunFile.flush`/:meth:`RunFile.close`. Call ``flush()`` right before saving a
checkpoint, so that every row up to the checkpoint is on disk when the run is resumed with
:meth:`RunFile.reopen`, which drops what was written after the checkpoint.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path

import h5py
import numpy as np

from .. import __version__, fields
from ..jsonable import numpy_default
from ..kernels.types import BreakMode
from ..model import TABLES

H5MD_VERSION = (1, 1)
BREAK_MODES = {int(m): m.name.lower() for m in BreakMode}  # {1: "tension", 2: "shear", 3: "lost"}


def _json_default(o):
    """numpy values as numbers and lists; anything else by its str() (configuration values)."""
    try:
        return numpy_default(o)
    except TypeError:
        return str(o)


def config_json(config: Mapping) -> str:
    """The configuration as JSON (numpy values converted, anything else by str)."""
    return json.dumps(config, default=_json_default, sort_keys=True)


def _write_attrs(group: h5py.Group, config: Mapping) -> None:
    """Mirror a nested configuration as groups and attributes, for browsing in h5dump/HDFView."""
    for key, value in config.items():
        key = str(key)
        if isinstance(value, Mapping):
            _write_attrs(group.require_group(key), value)
        elif value is None:
            continue  # kept in the JSON copy
        elif isinstance(value, (bool, int, float, str, np.generic)):
            group.attrs[key] = value
        else:
            try:
                arr = np.asarray(value)
                if arr.dtype.kind in "biuf":
                    group.attrs[key] = arr
                    continue
            except (ValueError, TypeError):
                pass
            group.attrs[key] = json.dumps(value, default=_json_default)


class _Element:
    """A time-dependent H5MD element: step, time and value grow together.

    It keeps its three datasets and its length and last step: h5py's lookups cost tens of
    microseconds each, and a run file's series elements are appended to thousands of times
    (the series of a tiny disc cost 1 ms a row, mostly in them). Only this object writes them
    while the file is open."""

    def __init__(self, group: h5py.Group):
        self.group = group
        self._ds = {name: group[name] for name in ("step", "time", "value")}
        self._n = self._ds["step"].shape[0]
        self._last = int(self._ds["step"][self._n - 1]) if self._n else None

    @classmethod
    def create(cls, parent: h5py.Group, name: str, sample_shape: tuple, dtype, unit: str,
               compress: bool = False) -> "_Element":
        g = parent.create_group(name)
        # Chunks of about 64 KiB: a snapshot appends one row and the file is flushed after it, so
        # every append recompresses the whole chunk it lands in (1 MiB chunks made a snapshot of a
        # 36-body disc cost 0.2 s, more than the 100 records between two snapshots)
        rows = max(1, min(1024, 2**16 // max(1, int(np.prod(sample_shape, dtype=np.int64)) * 8)))
        g.create_dataset("step", (0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
        t = g.create_dataset("time", (0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        t.attrs["unit"] = "s"
        kw = dict(compression="gzip", compression_opts=4, shuffle=True) if compress else {}
        v = g.create_dataset("value", (0, *sample_shape), maxshape=(None, *sample_shape), dtype=dtype,
                             chunks=(rows, *sample_shape), **kw)
        v.attrs["unit"] = unit
        return cls(g)

    def __len__(self) -> int:
        return self._n

    def last_step(self) -> int | None:
        return self._last

    def append(self, steps, times, values) -> None:
        steps, times = np.asarray(steps, np.int64), np.asarray(times, np.float64)
        n, k = self._n, len(steps)
        if k == 0:
            return
        for name, data in (("step", steps), ("time", times), ("value", values)):
            ds = self._ds[name]
            ds.resize(n + k, axis=0)
            ds[n:] = data
        self._n, self._last = n + k, int(steps[-1])

    def truncate(self, keep: int) -> None:
        for ds in self._ds.values():
            ds.resize(keep, axis=0)
        self._n = keep
        self._last = int(self._ds["step"][keep - 1]) if keep else None


class RunFile:
    """One run's HDF5 file (see module docstring and docs/output.md).

    path: file to create. config: the resolved configuration (nested dict of JSON-able values),
    stored in /parameters. overwrite: replace an existing file (else FileExistsError).
    flush_every: series rows buffered before they are written.
    """

    def __init__(self, path: str | Path, config: Mapping | None = None, *, overwrite: bool = False,
                 flush_every: int = 100, _file: h5py.File | None = None):
        if not (isinstance(flush_every, (int, np.integer)) and flush_every >= 1):
            raise ValueError(f"flush_every must be an integer >= 1, got {flush_every!r}")
        self.path = Path(path)
        self.flush_every = int(flush_every)
        self._buffer: dict[str, list[tuple[int, float, float]]] = {}
        self._units: dict[str, str] = {}
        self._elements: dict[str, _Element] = {}  # the elements written so far, by path, opened once
        self._rows = 0
        if _file is not None:
            self.f = _file
            self._units = {n: str(g["value"].attrs["unit"]) for n, g in self.f["observables"].items()}
            return
        if self.path.exists() and not overwrite:
            raise FileExistsError(f"{self.path} exists; pass overwrite=True to replace it, or use RunFile.reopen "
                                  f"to continue a resumed run")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.f = h5py.File(self.path, "w")
        self._write_header(config or {})

    # -- creation and resume --------------------------------------------------------------
    def _write_header(self, config: Mapping) -> None:
        h = self.f.create_group("h5md")
        h.attrs["version"] = np.array(H5MD_VERSION, dtype=np.int32)
        h.create_group("author").attrs["name"] = str(config.get("author", "gouge-warp user"))
        c = h.create_group("creator")
        c.attrs["name"], c.attrs["version"] = "gouge-warp", __version__
        p = self.f.create_group("parameters")
        p.attrs["config_json"] = config_json(config)
        _write_attrs(p, config)
        for name in ("observables", "particles", "connectivity", "events"):
            self.f.create_group(name)

    @classmethod
    def reopen(cls, path: str | Path, step: int, n_events: int | None = None, flush_every: int = 100) -> "RunFile":
        """Open an existing run file to continue a run restored at ``step``.

        Drops series rows and snapshots with a later step, and breakage events logged at
        ``step`` or later (an event's step is the step in which the bond broke, so a
        checkpoint at step S holds the events of steps < S); ``n_events`` (the restored
        event count) truncates the log to exactly that many rows instead.
        """
        try:
            f = h5py.File(path, "a")
        except OSError as e:
            if "unable to lock file" in str(e):
                # (HDF5 locks a file it writes: the run, or another resume of it, is still going;
                # seen on a GPU machine where a run outlived the call that started it)
                raise OSError(f"{path} is open for writing in another process: the run (or another resume of "
                              f"it) is still going. Wait for it to stop, or stop it, then resume") from None
            raise OSError(f"{path} cannot be opened ({e}); the run was probably killed while writing it. Move it "
                          f"aside to continue the run with a new run file (series before the resume are then "
                          f"only in the old one)") from None
        for root in ("observables", "particles", "connectivity"):
            f[root].visititems(lambda name, obj: cls._truncate_element(obj, step))
        if "breakage" in f["events"]:
            ev = f["events/breakage"]
            if n_events is None:
                n_events = int((ev["step"][:] < step).sum())  # steps never decrease along the log
            for ds in ev.values():
                ds.resize(min(n_events, ds.shape[0]), axis=0)
        return cls(path, flush_every=flush_every, _file=f)

    @staticmethod
    def _truncate_element(obj, step: int) -> None:
        if isinstance(obj, h5py.Group) and {"step", "time", "value"} <= set(obj.keys()):
            steps = obj["step"][:]
            _Element(obj).truncate(int(np.searchsorted(steps, step, side="right")))

    # -- model tables -----------------------------------------------------------------------
    def write_model(self, model) -> None:
        """Static tables of the model in /model (written once; later calls do nothing)."""
        if "model" in self.f:
            return
        g = self.f.create_group("model")

        def put(name, data, unit, doc):
            ds = g.create_dataset(name, data=np.asarray(data))
            ds.attrs["unit"], ds.attrs["description"] = unit, doc

        for t in TABLES:  # the model's declared tables that run.h5 carries
            if t.h5:
                put(t.h5, model.table(t.name), t.unit, t.doc)
        g.create_dataset("body_names", data=np.array(model.body_names, dtype=h5py.string_dtype()))
        q0 = model.q0_np[model.bond_body_a_np]
        put("bond_position0", q0[:, :2] + model.node_local_np[model.bond_node_np], "m",
            "initial world position of each bond's node")
        g.attrs["precision"], g.attrs["device"] = model.precision, model.device
        g.attrs["periodic"], g.attrs["period"] = bool(model.periodic), float(model.period if model.periodic else 0)
        g.attrs["law_json"] = json.dumps(model.law.to_dict(), default=_json_default)
        con = self.f["connectivity"].create_dataset(
            "bonds", data=np.stack([model.bond_body_a_np, model.bond_body_b_np], 1).astype(np.int64).reshape(-1, 2))
        con.attrs["particles_group"] = self.f["particles"].require_group("bodies").ref
        con.attrs["description"] = "body pair of each bond (one bond per bonded node contact)"

    # -- macroscopic series -------------------------------------------------------------------
    def append_series(self, values: Mapping[str, float | tuple[float, str]], *, step: int, time: float) -> None:
        """Append one sample of macroscopic quantities at ``step`` and ``time`` (s).

        values: {name: value} or {name: (value, unit)}; the unit (SI string, "1" when
        dimensionless) is required the first time a name appears and must not change. A sample
        at the same step as the last one of a quantity replaces it (a resumed run recording
        the checkpoint's step again); an earlier step is an error.
        """
        if not math.isfinite(time):
            raise ValueError(f"time must be finite (s), got {time!r}")
        rows = {}
        for name, v in values.items():  # check the whole sample before buffering any of it
            value, unit = v if isinstance(v, tuple) else (v, None)
            known = self._units.get(name)
            if unit is None and known is None:
                raise ValueError(f"series {name!r}: give its unit the first time, as (value, unit)")
            if unit is not None and known is not None and unit != known:
                raise ValueError(f"series {name!r}: unit {unit!r} differs from the stored {known!r}")
            last = self._last_step(name)
            if last is not None and int(step) < last:
                raise ValueError(f"series {name!r}: step {int(step)} is earlier than its last step {last}")
            rows[name] = (unit or known, (int(step), float(time), float(value)))
        for name, (unit, row) in rows.items():
            self._units.setdefault(name, unit)
            self._buffer.setdefault(name, []).append(row)
        self._rows += 1
        if self._rows >= self.flush_every:
            self.flush()

    def _last_step(self, name: str) -> int | None:
        rows = self._buffer.get(name)
        if rows:
            return rows[-1][0]
        el = self._element("observables", name)
        return el.last_step() if el is not None else None

    def _element(self, parent: str, name: str, create: tuple | None = None) -> "_Element | None":
        """The element ``name`` of the group at path ``parent``, opened once; made with
        ``create`` = (sample_shape, dtype, unit, compress) if it does not exist (else None)."""
        key = f"{parent}/{name}"
        el = self._elements.get(key)
        if el is None:
            group = self.f[parent]
            if name not in group:
                if create is None:
                    return None
                _Element.create(group, name, *create)
            el = self._elements[key] = _Element(group[name])
        return el

    def _flush_series(self) -> None:
        for name, rows in self._buffer.items():
            if not rows:
                continue
            el = self._element("observables", name, ((), np.float64, self._units[name], False))
            rows = self._merge_same_steps(name, el, rows)
            steps, times, vals = (np.array(c) for c in zip(*rows)) if rows else ([], [], [])
            if len(steps):
                el.append(steps, times, vals)
        self._buffer = {}
        self._rows = 0

    @staticmethod
    def _merge_same_steps(name, el: _Element, rows):
        """Rows to append, where a row at the same step as the previous one replaces it."""
        out: list[tuple[int, float, float]] = []
        last = el.last_step()
        for r in rows:  # steps never decrease (append_series checks)
            prev = out[-1][0] if out else last
            if prev is not None and r[0] == prev:
                if out:
                    out[-1] = r
                else:  # replace the stored last row
                    el.truncate(len(el) - 1)
                    out.append(r)
                continue
            out.append(r)
        return out

    # -- snapshots ------------------------------------------------------------------------------
    def write_snapshot(self, model, state, *, time: float | None = None, damage: np.ndarray | None = None,
                       extra: Mapping[str, tuple[np.ndarray, str]] | None = None) -> int:
        """Append a snapshot of every body's pose, velocity, damage and stress; return its index.

        time: s (default: the state's clock). damage: per-body damage (default: absolute damage).
        extra: more per-body arrays as {name: (values with first axis n_bodies, unit)}.
        """
        from ..damage import DamageCounter

        self.write_model(model)
        self.flush()
        step = int(np.array(state.step_index.numpy())[0])
        time = float(np.array(state.sim_time.numpy())[0]) if time is None else float(time)
        q = np.array(state.body_q.numpy(), dtype=np.float64).reshape(-1, 3)
        qd = np.array(state.body_qd.numpy(), dtype=np.float64).reshape(-1, 3)
        d = DamageCounter(model).subgrain(state) if damage is None else np.asarray(damage, np.float64)
        st = fields.subgrain_stress(model, state)
        t = st["tensor"]
        samples = {
            "position": (q[:, :2], "m"), "angle": (q[:, 2], "rad"),
            "velocity": (qd[:, :2], "m/s"), "angular_velocity": (qd[:, 2], "rad/s"),
            "damage": (d, "1"),
            "stress": (np.stack([t[:, 0, 0], t[:, 1, 1], t[:, 0, 1]], 1), "Pa"),
            "stress_mean": (st["mean"], "Pa"), "stress_shear": (st["shear"], "Pa"),
        }
        samples |= dict(extra or {})
        bodies = self.f["particles"].require_group("bodies")
        self._box(bodies, model)
        for name, (value, unit) in samples.items():
            self._append_sample("particles/bodies", name, np.asarray(value), unit, step, time, model.n_bodies)
        if model.n_bonds:  # (HDF5 cannot chunk a zero-length axis)
            intact = np.array(state.bond_intact.numpy())[: model.n_bonds].astype(np.int8)
            self._append_sample("connectivity", "bond_intact", intact, "1", step, time, model.n_bonds)
        return len(self._element("particles/bodies", "position")) - 1

    @staticmethod
    def _box(bodies: h5py.Group, model) -> None:
        if "box" in bodies:
            return
        box = bodies.create_group("box")
        box.attrs["dimension"] = 2
        box.attrs["boundary"] = np.array(["periodic" if model.periodic else "none", "none"],
                                         dtype=h5py.string_dtype())
        lo = np.array(model.grid_origin, dtype=np.float64)
        edges = np.array([model.period if model.periodic else model.nx * model.cell_size, model.ny * model.cell_size])
        box.create_dataset("edges", data=edges).attrs["unit"] = "m"
        box.create_dataset("offset", data=lo).attrs["unit"] = "m"

    def _append_sample(self, parent: str, name, value, unit, step, time, n_rows) -> None:
        if value.shape[:1] != (n_rows,):
            raise ValueError(f"snapshot field {name!r} must have {n_rows} rows, got shape {value.shape}")
        dtype = np.int8 if value.dtype == np.int8 else np.float64
        self._element(parent, name, (value.shape, dtype, unit, True)).append([step], [time], value[None])

    # -- breakage log ---------------------------------------------------------------------------
    def write_events(self, events: Mapping[str, np.ndarray], model, *, dt: float | None = None) -> int:
        """Append the new rows of the breakage log; return how many were added.

        events: the whole log so far, as State.breakage_events() gives it (bond, step, mode);
        rows already in the file are skipped. dt: the (constant) time step in s; when given,
        the event time (s) is stored as the end of the step in which the bond broke.
        """
        ev = self.f["events"].require_group("breakage")
        if "bond" not in ev:
            for name, dtype, unit in (("bond", np.int64, "1"), ("step", np.int64, "1"), ("mode", np.int8, "1"),
                                      ("body_a", np.int64, "1"), ("body_b", np.int64, "1"),
                                      ("time", np.float64, "s")):
                ds = ev.create_dataset(name, (0,), maxshape=(None,), dtype=dtype, chunks=(4096,))
                ds.attrs["unit"] = unit
            ev["mode"].attrs["meaning"] = json.dumps(BREAK_MODES)
            ev["time"].attrs["description"] = "end of the step in which the bond broke (NaN: dt not given)"
        n_old = ev["bond"].shape[0]
        bond = np.array(events["bond"], dtype=np.int64)[n_old:]
        step = np.array(events["step"], dtype=np.int64)[n_old:]
        mode = np.array(events["mode"], dtype=np.int8)[n_old:]
        k = len(bond)
        if k == 0:
            return 0
        cols = dict(bond=bond, step=step, mode=mode, body_a=model.bond_body_a_np[bond].astype(np.int64),
                    body_b=model.bond_body_b_np[bond].astype(np.int64),
                    time=(step + 1) * dt if dt is not None else np.full(k, np.nan))
        for name, data in cols.items():
            ev[name].resize(n_old + k, axis=0)
            ev[name][n_old:] = data
        return k

    # -- housekeeping ---------------------------------------------------------------------------
    def flush(self) -> None:
        """Write buffered series rows and flush the file to the operating system."""
        self._flush_series()
        self.f.flush()

    def close(self) -> None:
        if self.f.id.valid:
            self.flush()
            self.f.close()

    def __enter__(self) -> "RunFile":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_series(path: str | Path) -> dict[str, dict[str, np.ndarray | str]]:
    """All macroscopic series of a run file: {name: {step, time, value, unit}}."""
    out = {}
    with h5py.File(path, "r") as f:
        for name, g in f["observables"].items():
            out[name] = dict(step=g["step"][:], time=g["time"][:], value=g["value"][:],
                             unit=str(g["value"].attrs["unit"]))
    return out
