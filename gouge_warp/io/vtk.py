"""ParaView output: binary VTK XML PolyData (.vtp) snapshots and one .pvd collection per run.

A snapshot is four files in ``<run_dir>/vtk/`` (``NNNNNN`` is the snapshot index):

- ``subgrains_NNNNNN.vtp``: one polygon cell per free body (subgrain) with cell data
  ``body_id``, ``grain_id``, ``damage`` (NaN for a subgrain that started without bonds),
  ``velocity`` (vx, vy, 0; m/s), ``angular_velocity`` (rad/s), ``stress`` (symmetric tensor
  XX, YY, ZZ, XY, YZ, XZ, tension positive, Pa), ``stress_mean`` and ``stress_shear`` (Pa,
  see :mod:`gouge_warp.fields`), ``intact_bonds`` and ``free_contacts`` (contact slots, both
  passes), ``bonded_fraction`` and any extra arrays the scene passes;
- ``walls_NNNNNN.vtp``: one polygon per wall (teeth included, they are part of a block's
  polygon) with ``body_id``, ``velocity``, ``angular_velocity`` and ``force`` (the contact
  force on the wall in the last step, N/m);
- ``bonds_NNNNNN.vtp``: a line per pair of bodies joined by at least one intact bond;
- ``contacts_NNNNNN.vtp``: a line per pair in free (unbonded) contact.
Lines run from a free body's centroid to its partner's (nearest periodic image) or to the mean
contact point on a wall, with cell data ``body_a``, ``body_b``, ``count`` (slots),
``force`` (net force on body_a, vector, N/m), ``force_magnitude`` and ``normal_force`` (N/m).
Every file carries field data ``TimeValue`` (s) and ``step``. Points are float64 (m, z = 0).

The collection ``<run_dir>/snapshots.pvd`` lists every file with its time; each snapshot's
four files are the parts of one time step, so ParaView opens the whole run as one multiblock
time series. Every file is written atomically.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .. import fields
from .atomic import atomic_path, atomic_write_text

PARTS = ("subgrains", "walls", "bonds", "contacts")
VTK_DIR = "vtk"
PVD_NAME = "snapshots.pvd"


def _pyvista():
    import pyvista

    return pyvista


def _host(arr) -> np.ndarray:
    return np.array(arr.numpy(), copy=True)


# -- building the datasets ------------------------------------------------------------------
def _polygons(model, state, bodies: np.ndarray):
    """PolyData with one polygon per body of ``bodies`` (ascending), from the engine's nodes."""
    pv = _pyvista()
    if len(bodies) == 0:
        return pv.PolyData()
    q = _host(state.body_q).astype(np.float64).reshape(-1, 3)
    offset = _host(state.node_offset).astype(np.float64).reshape(-1, 2)
    chosen = np.zeros(model.n_bodies, dtype=bool)
    chosen[bodies] = True
    nodes = np.flatnonzero(chosen[model.node_body_np])  # a body's nodes are contiguous, in body order
    counts = np.diff(model.body_node_start_np)[bodies]
    pts = np.zeros((len(nodes), 3))
    pts[:, :2] = q[model.node_body_np[nodes], :2] + offset[nodes]
    faces = np.insert(np.arange(len(nodes)), np.cumsum(counts) - counts, counts)  # [n, i0..in-1, n, ...]
    return pv.PolyData(pts, faces=faces.astype(np.int64))


def _lines(start: np.ndarray, end: np.ndarray):
    pv = _pyvista()
    k = len(start)
    if k == 0:
        return pv.PolyData()
    pts = np.zeros((2 * k, 3))
    pts[0::2, :2], pts[1::2, :2] = start, end
    lines = np.column_stack([np.full(k, 2), 2 * np.arange(k), 2 * np.arange(k) + 1]).ravel()
    return pv.PolyData(pts, lines=lines.astype(np.int64))


def _vec3(v2: np.ndarray) -> np.ndarray:
    out = np.zeros((len(v2), 3))
    out[:, :2] = v2
    return out


def _sym_tensor6(t: np.ndarray) -> np.ndarray:
    """(n, 2, 2) -> ParaView's symmetric tensor order XX, YY, ZZ, XY, YZ, XZ."""
    out = np.zeros((len(t), 6))
    out[:, 0], out[:, 1], out[:, 3] = t[:, 0, 0], t[:, 1, 1], t[:, 0, 1]
    return out


def subgrain_dataset(model, state, damage: np.ndarray | None = None,
                     extra_cell_data: Mapping[str, np.ndarray] | None = None, slots: dict | None = None):
    """The subgrain polygons with their cell data (see module docstring)."""
    from ..damage import DamageCounter

    slots = slots if slots is not None else fields.slot_table(model, state)
    bodies = np.flatnonzero(model.body_kinematic_np == 0)
    poly = _polygons(model, state, bodies)
    if damage is None:
        damage = DamageCounter(model).subgrain(state)
    damage = np.asarray(damage, dtype=np.float64)
    if damage.shape != (model.n_bodies,):
        raise ValueError(f"damage must have one value per body ({model.n_bodies},), got shape {damage.shape}")
    qd = _host(state.body_qd).astype(np.float64).reshape(-1, 3)
    stress = fields.subgrain_stress(model, state, slots)
    counts = fields.contact_counts(model, slots)
    cd = poly.cell_data
    cd["body_id"] = bodies.astype(np.int32)
    cd["grain_id"] = model.body_grain_np[bodies].astype(np.int32)
    cd["damage"] = damage[bodies]
    cd["velocity"] = _vec3(qd[bodies, :2])
    cd["angular_velocity"] = qd[bodies, 2]
    cd["stress"] = _sym_tensor6(stress["tensor"][bodies])
    cd["stress_mean"] = stress["mean"][bodies]
    cd["stress_shear"] = stress["shear"][bodies]
    cd["intact_bonds"] = counts["bonded"][bodies].astype(np.int32)
    cd["free_contacts"] = counts["free"][bodies].astype(np.int32)
    cd["bonded_fraction"] = counts["bonded_fraction"][bodies]
    for name, values in (extra_cell_data or {}).items():
        values = np.asarray(values)
        if values.shape[0] != model.n_bodies:
            raise ValueError(f"extra cell data {name!r} must have one row per body ({model.n_bodies}), "
                             f"got shape {values.shape}")
        cd[name] = values[bodies]
    return poly


def wall_dataset(model, state):
    """The wall polygons (teeth included) with velocity and contact force."""
    walls = np.flatnonzero(model.body_kinematic_np == 1)
    poly = _polygons(model, state, walls)
    if len(walls):
        qd = _host(state.body_qd).astype(np.float64).reshape(-1, 3)
        f = _host(state.body_f_last).astype(np.float64).reshape(-1, 3)
        poly.cell_data["body_id"] = walls.astype(np.int32)
        poly.cell_data["velocity"] = _vec3(qd[walls, :2])
        poly.cell_data["angular_velocity"] = qd[walls, 2]
        poly.cell_data["force"] = _vec3(f[walls, :2])
    return poly


def pair_dataset(model, state, which: str, slots: dict | None = None):
    """Line set of bonded ("bond") or free-contact ("free") pairs with their forces."""
    p = fields.pair_forces(model, state, which, slots)
    poly = _lines(p["start"], p["end"])
    if len(p["body_a"]):
        cd = poly.cell_data
        cd["body_a"] = p["body_a"].astype(np.int32)
        cd["body_b"] = p["body_b"].astype(np.int32)
        cd["count"] = p["count"].astype(np.int32)
        cd["force"] = _vec3(p["force"])
        cd["force_magnitude"] = np.hypot(p["force"][:, 0], p["force"][:, 1])
        cd["normal_force"] = p["normal_force"]
    return poly


# -- writing ----------------------------------------------------------------------------------
def _save(poly, path: Path, time: float, step: int) -> None:
    poly.field_data["TimeValue"] = np.array([time], dtype=np.float64)
    poly.field_data["step"] = np.array([step], dtype=np.int64)
    with atomic_path(path) as tmp:
        poly.save(tmp, binary=True)


def write_vtk_snapshot(run_dir: str | Path, index: int, time: float, model, state,
                       damage: np.ndarray | None = None,
                       extra_cell_data: Mapping[str, np.ndarray] | None = None) -> dict[str, Path]:
    """Write snapshot ``index`` (subgrains, walls, bonds, contacts) under ``run_dir/vtk``.

    time: simulated time of the snapshot, s. damage: per-body damage (n_bodies,), NaN where
    undefined; None computes absolute damage with :class:`~gouge_warp.damage.DamageCounter`.
    extra_cell_data: more per-body arrays (first axis n_bodies) for the subgrain polygons,
    e.g. relative damage. Returns {part: path} in PARTS order, paths relative to ``run_dir``.
    """
    if not (isinstance(index, (int, np.integer)) and index >= 0):
        raise ValueError(f"snapshot index must be an integer >= 0, got {index!r}")
    if not math.isfinite(time):
        raise ValueError(f"snapshot time must be finite (s), got {time!r}")
    run_dir = Path(run_dir)
    step = int(_host(state.step_index)[0])
    slots = fields.slot_table(model, state)
    data = {
        "subgrains": subgrain_dataset(model, state, damage, extra_cell_data, slots),
        "walls": wall_dataset(model, state),
        "bonds": pair_dataset(model, state, "bond", slots),
        "contacts": pair_dataset(model, state, "free", slots),
    }
    out = {}
    for part, poly in data.items():
        rel = Path(VTK_DIR) / f"{part}_{int(index):06d}.vtp"
        _save(poly, run_dir / rel, float(time), step)
        out[part] = rel
    return out


class PvdCollection:
    """The run's ``snapshots.pvd``: every snapshot file with its time, rewritten atomically.

    Opening a folder that already has a collection (a resumed run) keeps its entries; call
    :meth:`drop_after` with the checkpoint's time to forget snapshots the restarted run will
    write again.
    """

    def __init__(self, run_dir: str | Path, name: str = PVD_NAME):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / name
        self.entries: list[tuple[float, str, str]] = []  # (time s, part name, file relative to run_dir)
        if self.path.exists():
            self.entries = self._read(self.path)

    @staticmethod
    def _read(path: Path) -> list[tuple[float, str, str]]:
        root = ET.parse(path).getroot()
        out = []
        for ds in root.iter("DataSet"):
            out.append((float(ds.get("timestep", 0.0)), ds.get("name", ""), ds.get("file")))
        return out

    def add(self, time: float, files: Mapping[str, str | Path] | Sequence[str | Path]) -> None:
        """Add one time step (time in s) made of ``files`` (as returned by write_vtk_snapshot).

        An existing time step with the same time is replaced.
        """
        if not math.isfinite(time):
            raise ValueError(f"time must be finite (s), got {time!r}")
        items = files.items() if isinstance(files, Mapping) else [(Path(f).stem.rsplit("_", 1)[0], f) for f in files]
        self.entries = [e for e in self.entries if e[0] != float(time)]
        self.entries += [(float(time), str(part), Path(f).as_posix()) for part, f in items]
        self.write()

    def drop_after(self, time: float) -> None:
        """Forget time steps later than ``time`` (s) and rewrite the collection."""
        self.entries = [e for e in self.entries if e[0] <= time]
        self.write()

    @property
    def times(self) -> list[float]:
        """Times of the snapshots in the collection, s, ascending."""
        return sorted({e[0] for e in self.entries})

    @property
    def next_index(self) -> int:
        """The index for the next snapshot (snapshots numbered 0, 1, ... in time order)."""
        return len(self.times)

    def write(self) -> None:
        root = ET.Element("VTKFile", type="Collection", version="1.0", byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection")
        order = {p: k for k, p in enumerate(PARTS)}
        parts_seen: dict[str, int] = {}
        for t, part, f in sorted(self.entries, key=lambda e: (e[0], order.get(e[1], len(order)), e[1])):
            idx = parts_seen.setdefault(part, len(parts_seen))
            ET.SubElement(coll, "DataSet", timestep=repr(t), group="", part=str(idx), name=part, file=f)
        ET.indent(root)
        atomic_write_text(self.path, '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")


# -- pictures -----------------------------------------------------------------------------------
def render_snapshot(run_dir: str | Path, files: Mapping[str, str | Path], png: str | Path,
                    scalars: str | None = "damage", cmap: str = "viridis", clim: tuple[float, float] | None = None,
                    lines: Sequence[str] = ("contacts",), line_cmap: str = "plasma",
                    window_size: tuple[int, int] = (1200, 1000), title: str | None = None) -> Path:
    """Render one snapshot offscreen to ``png`` (pyvista/VTK, no display needed).

    scalars: subgrain cell array to colour by (grey where NaN; None: plain light grey).
    lines: which line sets to draw over the polygons ("contacts", "bonds" or both), coloured by
    force_magnitude (N/m) on one shared scale. Walls are grey. Polygons are triangulated for
    drawing so that non-convex subgrains and toothed blocks are filled right with any VTK.
    Returns the PNG's path.
    """
    pv = _pyvista()
    run_dir = Path(run_dir)
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.set_background("white")
    bar = dict(color="black", vertical=False, position_x=0.55, position_y=0.03, height=0.06, width=0.4,
               title_font_size=16, label_font_size=14, fmt="%.3g")
    sub = pv.read(run_dir / files["subgrains"])
    walls = pv.read(run_dir / files["walls"])
    size = max((m.length for m in (sub, walls) if m.n_points), default=1.0)

    def lift(mesh, k):  # lines drawn in the polygons' plane would hide behind them
        return mesh.translate((0.0, 0.0, k * 1e-3 * size), inplace=False)

    if sub.n_cells:
        if scalars is None:
            plotter.add_mesh(sub.triangulate(), color="#e4e4e4", lighting=False)
        else:
            plotter.add_mesh(sub.triangulate(), scalars=scalars, cmap=cmap, clim=clim, nan_color="#c8c8c8",
                             lighting=False, scalar_bar_args=dict(title=scalars, **bar))
        plotter.add_mesh(lift(sub.extract_all_edges(), 1), color="#303030", line_width=0.6, lighting=False)
    if walls.n_cells:
        plotter.add_mesh(walls.triangulate(), color="#9a9a9a", lighting=False)
    line_sets = [pv.read(run_dir / files[name]) for name in lines]
    line_sets = [m for m in line_sets if m.n_cells]
    if line_sets:
        top = max(float(m.cell_data["force_magnitude"].max()) for m in line_sets)
        for k, m in enumerate(line_sets):
            plotter.add_mesh(lift(m, 2), scalars="force_magnitude", cmap=line_cmap, clim=(0.0, top), line_width=2.5,
                             lighting=False, show_scalar_bar=(k == 0),
                             scalar_bar_args=bar | dict(title="force (N/m)", position_x=0.05))
    if title:
        plotter.add_text(title, color="black", font_size=12)
    plotter.view_xy()
    plotter.enable_parallel_projection()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(png))
    plotter.close()
    return png
