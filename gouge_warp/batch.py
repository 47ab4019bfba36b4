"""Batched worlds: several independent scenes of the same kind in one Model and State, stepped
by the same kernels, one launch per stage.

How worlds are kept apart: every body carries its world's index (``Model.body_world``) and
every world has its own cells in the shared broadphase grid (its own origin, cell size, rows and
columns, skin and rebuild flag: ``GridLayout``), so a node only ever reads segments of its own
world and contacts never cross worlds. The worlds keep their own coordinates. Placing them
apart in space would have been simpler, but an offset changes the round-off of every position,
and then a world's series could not equal its single run bit for bit (float64 keeps ~16
digits: 1 m away from the origin, a 1e-9 m gap keeps 7 of them).

What differs per world: the contact-law constants (k_n, k_t, mu, gamma, k_bond and the bond
strengths), the detection distances, the grid layout, the integration's constants and the time
step (each world steps with its own ``dt``, so a member is the run it would be alone). Walls,
servos and products are per body, hence per world already.

Each world's own single Model (``members``) stays the host-side description its scene reads
(its tables, names, bond table); ``WorldState`` and ``WorldControl`` are the views of the shared
State and Control a scene works with, in that world's own numbering (bodies, nodes, bonds and
cells from 0). On the CPU the shared step does, per world, exactly the arithmetic of the world's
single run in the same order (threads run in index order and a world's indices keep their
order), so the states are bit-identical; on CUDA they differ by the order of the atomics, as two
CUDA runs of one scene do.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import warp as wp

from .declared import warp_dtype
from .kernels.broadphase import grid_struct
from .kernels.data import fill
from .kernels.types import Status, StatusEntry

# Model arrays holding indices, and what they index (offset by that world's first one). A
# negative value means "none" and stays as it is.
_INDEX_OF = {
    "node_body": "body", "node_next": "node", "node_prev": "node", "bond_node": "node", "bond_partner": "body",
    "bond_segment": "node", "bond_body_a": "body", "bond_body_b": "body", "slot_partner0": "body",
    "slot_bond0": "bond", "body_node_first": "node",
}
# State and Contacts fields holding indices (the same rule)
_STATE_INDEX_OF = {"slot_partner": "body", "slot_bond": "bond", "candidate_partner": "body",
                   "candidate_segment": "node", "candidate_bond": "bond", "cell_items": "node", "event_bond": "bond"}
# what each declared length counts, per world
_ROWS_OF = {"n_bodies": "body", "n_nodes": "node", "n_slots": "slot", "n_bond_rows": "bond", "n_cells": "cell"}


class HostCopies:
    """Host copies of the shared arrays, made once per chunk for every world's records: on a GPU
    each world's view would otherwise copy the whole batch's array to the host for its few rows
    (20 worlds, 20 copies of every array a record reads). The batch runner forgets them after
    each chunk of steps, and a view's ``assign`` after it writes. (On the CPU a Warp array's
    ``numpy()`` is the memory itself, so nothing is copied either way.)"""

    def __init__(self):
        self._copies: dict[int, tuple] = {}

    def of(self, array) -> np.ndarray:
        hit = self._copies.get(id(array))
        if hit is None or hit[0] is not array:
            hit = self._copies[id(array)] = (array, array.numpy())
        return hit[1]

    def forget(self) -> None:
        self._copies.clear()


def _starts(models, count) -> np.ndarray:
    return np.concatenate([[0], np.cumsum([count(m) for m in models])]).astype(np.int64)


def batch_models(models) -> "Model":
    """One Model holding ``models`` (finalized single scenes) as worlds 0, 1, ...

    The members must share the device, the precision, periodicity (the kernel variant) and
    the number of contact slots per node; everything else may differ.
    """
    from .model import FIELDS, TABLES, Model

    models = list(models)
    if not models:
        raise ValueError("a batch needs at least one model")
    first = models[0]
    for k, m in enumerate(models):
        for attr in ("device", "precision", "periodic", "slots", "corner_wedge"):
            if getattr(m, attr) != getattr(first, attr):
                raise ValueError(f"world {k} has {attr} = {getattr(m, attr)!r}, world 0 has {getattr(first, attr)!r}: "
                                 f"the worlds of a batch must share it")
        if getattr(m, "n_worlds", 1) != 1:
            raise ValueError(f"world {k} is itself a batch; batch single scenes only")
    b = Model()
    b.members = models
    b.host = HostCopies()
    b.n_worlds = len(models)
    b.device, b.precision, b.types = first.device, first.precision, first.types
    b.periodic, b.slots, b.options, b.law = first.periodic, first.slots, first.options, first.law
    b.corner_wedge = first.corner_wedge
    b.period, b.period_x0, b.gravity = first.period, first.period_x0, first.gravity
    b.starts = SimpleNamespace(
        body=_starts(models, lambda m: m.n_bodies), node=_starts(models, lambda m: m.n_nodes),
        bond=_starts(models, lambda m: m.n_bonds), cell=_starts(models, lambda m: m.n_cells),
        slot=_starts(models, lambda m: m.n_slots))
    b.n_bodies, b.n_nodes = int(b.starts.body[-1]), int(b.starts.node[-1])
    b.n_bonds, b.n_cells = int(b.starts.bond[-1]), int(b.starts.cell[-1])
    b.n_dynamic = sum(m.n_dynamic for m in models)
    b.cell_capacity = max(m.cell_capacity for m in models)
    if b.n_cells * b.cell_capacity > 2**31 - 1:  # (one int32-indexed array of grid items)
        raise ValueError(f"a batch of {len(models)} worlds would have {b.n_cells} grid cells of {b.cell_capacity} "
                         "segments, more than 2^31 - 1 items: batch fewer worlds together (--batch)")
    b.node_list_capacity = max(m.node_list_capacity for m in models)
    b.body_names = [f"world {k}: {name}" for k, m in enumerate(models) for name in m.body_names]
    b.body_motion = [x for m in models for x in m.body_motion]
    b.world_dt_critical = [m.dt_critical for m in models]
    b.dt_critical = min(b.world_dt_critical)
    b.dt_critical_body = -1
    b.overlap_limit = min(m.overlap_limit for m in models)
    b.runaway_step = min(m.runaway_step for m in models)

    def joined(name: str, arrays, rows: str | None) -> np.ndarray:
        """Concatenate the members' arrays of ``name``, offsetting indices."""
        parts = []
        for k, (m, a) in enumerate(zip(models, arrays)):
            a = np.asarray(a)
            if rows == "bond":
                a = a[: m.n_bonds]  # (a model without bonds has one placeholder row)
            what = _INDEX_OF.get(name)
            if what is not None:
                a = np.where(a >= 0, a + getattr(b.starts, what)[k], a).astype(a.dtype)
            parts.append(a)
        out = np.concatenate(parts)
        if rows == "bond" and len(out) == 0:
            out = np.asarray(arrays[0])[:1]
        return out

    # host tables
    for t in TABLES:
        arrays = [m.table(t.name) for m in models]
        if t.name in ("body_node_start", "input_vertex_start"):  # run starts: offset by the rows before
            off = np.concatenate([[0], np.cumsum([a[-1] for a in arrays])])
            v = np.concatenate([a[:-1] + off[k] for k, a in enumerate(arrays)] + [[off[-1]]])
            setattr(b, t.name + "_np", v.astype(arrays[0].dtype))
            continue
        setattr(b, t.name + "_np", joined(t.name, arrays, "bond" if t.name.startswith("bond_") else None))
    b.bond_pairs_np = np.zeros((0, 2), dtype=np.int64)  # (each world's own pairs are on its member)
    b.bonds_missing = np.zeros((0, 2), dtype=np.int64)
    b.body_initial_bonds_np = np.concatenate([m.body_initial_bonds_np for m in models])

    # device arrays: the members' own (so the initial frames and slots are exactly theirs)
    for f in FIELDS:
        if f.name in ("body_world", "cell_world"):
            continue
        rows = _ROWS_OF.get(f.length)
        values = joined(f.name, [getattr(m, f.name).numpy() for m in models], rows)
        setattr(b, f.name, wp.array(values, dtype=warp_dtype(b.types, f.dtype), device=b.device))
    world_of = lambda what: np.repeat(np.arange(b.n_worlds, dtype=np.int32), np.diff(getattr(b.starts, what)))  # noqa: E731
    b.body_world = wp.array(world_of("body"), dtype=wp.int32, device=b.device)
    b.cell_world = wp.array(world_of("cell"), dtype=wp.int32, device=b.device)
    b.body_world_np = world_of("body")

    # per-world constants: each member's own structs, its cells moved to its place in the grid
    _, GridLayout = grid_struct(b.precision)
    b.world_structs = []
    for k, m in enumerate(models):
        own = m.world_structs[0]
        lay = own["layout"]
        layout = fill(GridLayout(), origin=lay.origin, inv_cell=lay.inv_cell, nx=lay.nx, ny=lay.ny,
                      cell_base=int(b.starts.cell[k]), inflate=lay.inflate, half_skin=lay.half_skin, period=lay.period)
        b.world_structs.append(dict(own, layout=layout))
    b._make_data()
    return b


class _View:
    """A world's rows of a shared device array, in the world's own numbering (read only, but
    for ``assign`` of the whole world's rows)."""

    def __init__(self, batch, array, lo: int, hi: int, offset: int = 0):
        self.batch, self.array, self.lo, self.hi, self.offset = batch, array, lo, hi, offset

    def numpy(self) -> np.ndarray:
        a = self.batch.host.of(self.array)[self.lo:self.hi]
        if self.offset:
            return np.where(a >= 0, a - self.offset, a).astype(a.dtype)
        return a.copy()  # (the caller's to change: not the shared copy every world reads)

    @property
    def shape(self):
        return (self.hi - self.lo,) + tuple(self.array.shape[1:])

    def assign(self, values) -> None:
        full = self.array.numpy()
        full[self.lo:self.hi] = np.asarray(values).reshape(full[self.lo:self.hi].shape)
        self.array.assign(wp.array(full, dtype=self.array.dtype, device=self.array.device))
        self.batch.host.forget()


class WorldState:
    """World ``k`` of a batched State, as the State its scene would have alone (see the module
    docstring): the fields a scene, the products and checkpoints read, in the world's own
    numbering."""

    def __init__(self, batch_model, state, k: int):
        self.batch, self.shared, self.world = batch_model, state, k
        self.model = batch_model.members[k]
        self.contacts = SimpleNamespace(_world=self)
        from .contacts import FIELDS as CONTACT_FIELDS
        from .state import FIELDS as STATE_FIELDS

        for f in STATE_FIELDS:
            if f.name.startswith("event_"):
                continue  # (the shared log holds every world's events: see breakage_events)
            setattr(self, f.name, self._view(state, f))
        for f in CONTACT_FIELDS:
            if f.name == "cell_items":
                continue  # (repacked to the world's own cell capacity in arrays())
            setattr(self.contacts, f.name, self._view(state.contacts, f))
        self.contacts.arrays = self._contact_arrays

    def _view(self, owner, f):
        s, k = self.batch.starts, self.world
        array = getattr(owner, f.name)
        rows = _ROWS_OF.get(f.length)
        if f.length == "n_worlds":
            return _View(self.batch, array, k, k + 1)
        if f.length in ("one", "status_size") or rows is None:
            return _View(self.batch, array, 0, array.shape[0])
        starts = getattr(s, rows)
        lo, hi = int(starts[k]), int(starts[k + 1])
        if rows == "bond" and hi == lo:
            hi = lo + 1  # a world without bonds: its placeholder row (never read)
        what = _STATE_INDEX_OF.get(f.name)
        return _View(self.batch, array, lo, hi, int(getattr(s, what)[k]) if what else 0)

    @property
    def step(self) -> int:
        return int(self.batch.host.of(self.shared.step_index)[self.world])

    @property
    def time(self) -> float:
        return float(self.batch.host.of(self.shared.sim_time)[self.world])

    def _contact_arrays(self) -> dict[str, np.ndarray]:
        from .contacts import FIELDS as CONTACT_FIELDS

        out = {}
        for f in CONTACT_FIELDS:
            if not f.checkpoint:
                continue
            if f.name == "cell_items":
                out[f.name] = self._own_cell_items()
            else:
                out[f.name] = getattr(self.contacts, f.name).numpy()
        return out

    def _own_cell_items(self) -> np.ndarray:
        """The world's cell lists at its own cell capacity (what its single run stores)."""
        s, k, m = self.batch.starts, self.world, self.model
        cap, own = self.batch.cell_capacity, m.cell_capacity
        host = self.batch.host.of
        items = host(self.shared.contacts.cell_items)[s.cell[k] * cap:s.cell[k + 1] * cap].reshape(-1, cap)
        counts = host(self.shared.contacts.cell_count)[s.cell[k]:s.cell[k + 1]]
        out = np.zeros((m.n_cells, own), dtype=items.dtype)
        n = min(cap, own)
        out[:, :n] = items[:, :n]
        keep = np.arange(own)[None, :] < np.minimum(counts, own)[:, None]
        out = np.where(keep, out - s.node[k], 0).astype(items.dtype)
        return out.reshape(-1)

    def arrays(self) -> dict[str, np.ndarray]:
        """The checkpointed fields of this world as its single run holds them."""
        from .state import FIELDS as STATE_FIELDS

        out = {f.name: getattr(self, f.name).numpy() for f in STATE_FIELDS if f.checkpoint and
               not f.name.startswith("event_") and f.name != "event_count"}
        ev = self.breakage_events()
        rows = max(self.model.n_bonds, 1)
        for name, key in (("event_bond", "bond"), ("event_step", "step"), ("event_mode", "mode")):
            a = np.zeros(rows, dtype=np.int32)
            a[: len(ev[key])] = ev[key]
            out[name] = a
        out["event_count"] = np.array([len(ev["bond"])], dtype=np.int32)
        out["status"] = self._own_status()
        return out | self._contact_arrays()

    def _own_status(self) -> np.ndarray:
        """The status word as the world's single run has it: its own rebuilds (a batch starts at
        step 0) and, if the bad body is its own, that body."""
        st = self.batch.host.of(self.shared.status).copy()
        b = int(st[StatusEntry.BAD_BODY])
        lo, hi = self.batch.starts.body[self.world], self.batch.starts.body[self.world + 1]
        if lo <= b < hi:
            st[StatusEntry.BAD_BODY] = b - lo
        elif int(st[StatusEntry.FLAGS]) & int(Status.NONFINITE | Status.RUNAWAY | Status.DEEP_PENETRATION):
            # another world's failure: not this one's (its flags go with that world's body)
            st[StatusEntry.FLAGS] &= ~int(Status.NONFINITE | Status.RUNAWAY | Status.DEEP_PENETRATION)
            st[StatusEntry.BAD_BODY] = st[StatusEntry.BAD_STEP] = 0
        st[StatusEntry.REBUILDS] = int(self.batch.host.of(self.shared.contacts.rebuild_count)[self.world])
        return st

    def load_arrays(self, arrays, new_grid: bool = False) -> None:
        raise NotImplementedError("a batched world is not restored in place: resume its own run folder "
                                  "(gouge-warp resume), which continues it as a single scene")

    def mean_force(self) -> np.ndarray:
        n = self.step - int(self.f_sum_start.numpy()[0])
        total = self.body_f_sum.numpy().astype(np.float64)
        return total / n if n > 0 else self.body_f_last.numpy().astype(np.float64)

    def reset_mean_force(self) -> None:
        s, k = self.batch.starts, self.world
        f = self.shared.body_f_sum.numpy()
        f[s.body[k]:s.body[k + 1]] = 0
        self.shared.body_f_sum.assign(wp.array(f, dtype=self.shared.body_f_sum.dtype, device=self.batch.device))
        start = self.shared.f_sum_start.numpy()
        start[k] = self.step
        self.shared.f_sum_start.assign(wp.array(start, dtype=wp.int32, device=self.batch.device))
        self.batch.host.forget()

    def breakage_events(self) -> dict[str, np.ndarray]:
        host, sh = self.batch.host.of, self.shared
        n = min(int(host(sh.event_count)[0]), sh.event_bond.shape[0])
        ev = dict(bond=host(sh.event_bond)[:n], step=host(sh.event_step)[:n], mode=host(sh.event_mode)[:n])
        lo, hi = self.batch.starts.bond[self.world], self.batch.starts.bond[self.world + 1]
        sel = (ev["bond"] >= lo) & (ev["bond"] < hi)
        return dict(bond=(ev["bond"][sel] - lo).astype(ev["bond"].dtype), step=ev["step"][sel], mode=ev["mode"][sel])

    # the structs kernels take are the shared State's: a world view is never launched on
    def body_data(self):  # pragma: no cover - guard
        raise TypeError("a WorldState is a view for scenes and products; step the shared State")


def world_control(batch_control, batch_model, k: int):
    """World ``k``'s Control: a Control of its own model whose ``push`` also copies its rows
    into the shared Control (what the shared step reads)."""
    from .state import CONTROL_FIELDS, Control

    class WorldControl(Control):
        def push(self) -> None:
            lo, hi = batch_model.starts.body[k], batch_model.starts.body[k + 1]
            for f in CONTROL_FIELDS:
                getattr(batch_control, f.name + "_np")[lo:hi] = getattr(self, f.name + "_np")
            batch_control.push()

    return WorldControl(batch_model.members[k])


def batch_state(batch_model, states):
    """The shared State of a batch: the members' states (as their scenes left them after
    ``start``), joined with their indices offset and their cell lists moved to the shared cell
    capacity."""
    from .contacts import FIELDS as CONTACT_FIELDS
    from .state import FIELDS as STATE_FIELDS

    b = batch_model
    shared = b.state()  # (each world keeps its own step count: members may start at different steps)
    for owner_of, fields in ((lambda s: s, STATE_FIELDS), (lambda s: s.contacts, CONTACT_FIELDS)):
        for f in fields:
            if f.name.startswith("node_list_"):
                continue  # (made from the joined grid below)
            arrays = [getattr(owner_of(s), f.name).numpy() for s in states]
            if f.name == "cell_items":
                values = _join_cells(b, states, arrays)
            elif f.name == "rebuild_count":
                # each world's rebuilds so far: its status word's (a restored member's own count)
                values = np.array([int(s.status.numpy()[StatusEntry.REBUILDS]) for s in states], dtype=np.int32)
            elif f.length == "n_worlds":
                values = np.concatenate(arrays)
            elif f.name in ("event_bond", "event_step", "event_mode", "event_count"):
                continue  # (joined below)
            elif f.name == "status":
                if any(int(a[StatusEntry.FLAGS]) for a in arrays):
                    raise ValueError("a batch starts from members without status flags")
                values = np.max(np.stack(arrays), axis=0)  # (counters and high-water marks: the largest)
            elif f.length in ("one", "status_size"):
                if any(np.any(a != arrays[0]) for a in arrays):
                    raise ValueError(f"the members of a batch must start alike in {f.name} (the same step)")
                values = arrays[0]
            else:
                rows = _ROWS_OF[f.length]
                what = _STATE_INDEX_OF.get(f.name)
                parts = []
                for k, (m, a) in enumerate(zip(b.members, arrays)):
                    if rows == "bond":
                        a = a[: m.n_bonds]
                    if what is not None:
                        a = np.where(a >= 0, a + getattr(b.starts, what)[k], a).astype(a.dtype)
                    parts.append(a)
                values = np.concatenate(parts)
                if rows == "bond" and len(values) == 0:
                    values = arrays[0][:1]
            target = getattr(owner_of(shared), f.name)
            target.assign(wp.array(values, dtype=target.dtype, device=b.device))
    # the breakage logs, one after the other (a world's view keeps its own events in their order)
    logs = [s.breakage_events() for s in states]
    n = sum(len(e["bond"]) for e in logs)
    for name, key in (("event_bond", "bond"), ("event_step", "step"), ("event_mode", "mode")):
        target = getattr(shared, name)
        values = np.zeros(target.shape[0], dtype=np.int32)
        if n:
            parts = [e[key] + (b.starts.bond[k] if key == "bond" else 0) for k, e in enumerate(logs)]
            values[:n] = np.concatenate(parts)
        target.assign(wp.array(values, dtype=wp.int32, device=b.device))
    shared.event_count.assign(wp.array([n], dtype=wp.int32, device=b.device))
    from .kernels.broadphase import remake_node_lists

    remake_node_lists(b, shared)  # (from the joined grid: the members' lists are not joined)
    return shared


def _join_cells(b, states, arrays) -> np.ndarray:
    cap = b.cell_capacity
    out = np.zeros((b.n_cells, cap), dtype=np.int32)
    for k, (m, a) in enumerate(zip(b.members, arrays)):
        own = a.reshape(m.n_cells, m.cell_capacity)
        n = min(cap, m.cell_capacity)
        out[b.starts.cell[k]:b.starts.cell[k + 1], :n] = own[:, :n] + b.starts.node[k]
    return out.reshape(-1)
