"""ParaView output: .vtp snapshots and the .pvd collection read back with pyvista; the
Love-Weber subgrain stress; atomic writes."""

import numpy as np
import pytest
pv = pytest.importorskip("pyvista")
from scenes import make, rect
from test_io_checkpoint import A, bonded_scene

from gouge_warp import fields
from gouge_warp.damage import DamageCounter
from gouge_warp.io.atomic import atomic_path, atomic_write_csv, atomic_write_text
from gouge_warp.io.vtk import PARTS, PvdCollection, write_vtk_snapshot
from gouge_warp.model import ModelBuilder


def _free_pairs(model, state):
    """Pairs in free contact, straight from the slot arrays."""
    part = state.contacts.slot_partner.numpy()
    node_body = np.repeat(model.node_body_np, model.slots)
    on = (part >= 0) & (state.contacts.slot_bond.numpy() < 0) & ((state.contacts.slot_fn.numpy() != 0) | (state.contacts.slot_ft.numpy() != 0))
    return {(min(a, b), max(a, b)) for a, b in zip(node_body[on], part[on])}


def test_snapshots_and_collection_read_back(tmp_path):
    model, sim, state, control = bonded_scene("cpu")
    pvd = PvdCollection(tmp_path)
    times, expected = [], []
    for index in range(3):
        sim.run(state, control, 30)
        relative = np.where(np.isnan(DamageCounter(model).subgrain(state)), np.nan, 0.25)
        files = write_vtk_snapshot(tmp_path, index, state.time, model, state,
                                   extra_cell_data={"damage_relative": relative})
        assert list(files) == list(PARTS)
        pvd.add(state.time, files)
        times.append(state.time)
        intact = state.bond_intact.numpy()[: model.n_bonds].astype(bool)
        bonded = {(min(a, b), max(a, b)) for a, b in zip(model.bond_body_a_np[intact], model.bond_body_b_np[intact])}
        expected.append(dict(bonds=len(bonded), contacts=len(_free_pairs(model, state)),
                             damage=DamageCounter(model).subgrain(state), qd=state.body_qd.numpy().copy(),
                             contour4=state.body_q.numpy()[4, :2] + state.node_offset.numpy()[
                                 model.body_node_start_np[4]:model.body_node_start_np[5]]))
    assert expected[0]["contacts"] > 0 and expected[0]["bonds"] > 0

    reader = pv.get_reader(tmp_path / "snapshots.pvd")
    assert reader.time_values == pytest.approx(times, rel=0, abs=0)
    dyn = np.flatnonzero(model.body_kinematic_np == 0)
    for k, t in enumerate(times):
        reader.set_active_time_value(t)
        sub, walls, bonds, contacts = reader.read()
        assert sub.n_cells == model.n_dynamic
        assert sub.n_points == int(np.diff(model.body_node_start_np)[dyn].sum())
        for name in ("body_id", "grain_id", "damage", "velocity", "angular_velocity", "stress", "stress_mean",
                     "stress_shear", "intact_bonds", "free_contacts", "bonded_fraction", "damage_relative"):
            assert name in sub.cell_data, name
        assert sub.cell_data["stress"].shape == (model.n_dynamic, 6)
        assert np.array_equal(sub.cell_data["body_id"], dyn)
        assert np.array_equal(sub.get_cell(4).points[:, :2], expected[k]["contour4"])  # the hexagon
        assert np.array_equal(sub.cell_data["damage"], expected[k]["damage"][dyn], equal_nan=True)
        assert np.array_equal(sub.cell_data["velocity"][:, :2], expected[k]["qd"][dyn, :2])
        assert walls.n_cells == 2 and set(walls.cell_data.keys()) >= {"body_id", "velocity", "force"}
        assert bonds.n_cells == expected[k]["bonds"]
        assert contacts.n_cells == expected[k]["contacts"]
        for lines in (bonds, contacts):
            if lines.n_cells:
                assert set(lines.cell_data.keys()) >= {"body_a", "body_b", "count", "force", "force_magnitude",
                                                       "normal_force"}
        assert sub.field_data["TimeValue"][0] == t


def test_collection_survives_reopen_and_drops_later_steps(tmp_path):
    pvd = PvdCollection(tmp_path)
    for k, t in enumerate((0.0, 1e-6, 2e-6)):
        pvd.add(t, {p: f"vtk/{p}_{k:06d}.vtp" for p in PARTS})
    again = PvdCollection(tmp_path)
    assert again.times == [0.0, 1e-6, 2e-6] and len(again.entries) == 12
    again.drop_after(1e-6)
    assert PvdCollection(tmp_path).times == [0.0, 1e-6] and again.next_index == 2
    again.add(1e-6, [f"vtk/{p}_000009.vtp" for p in PARTS])  # same time: replaced, not doubled
    files = [e[2] for e in PvdCollection(tmp_path).entries if e[0] == 1e-6]
    assert sorted(files) == sorted(f"vtk/{p}_000009.vtp" for p in PARTS)


def test_love_weber_stress_of_a_squeezed_block():
    """A square pressed between two fixed walls: sigma_yy = -F / width, sigma_xx = 0."""
    delta = 2e-9
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A))
    b.add_wall(rect(0, -A + delta, 3 * A, A))
    b.add_wall(rect(0, A - delta, 3 * A, A))
    model, sim, state, control = make(b, "cpu", gamma=0.0, mu_p=0.5)
    sim.step(state, control)
    force_top = state.body_f_last.numpy()[2, 1]
    assert force_top > 0
    s = fields.subgrain_stress(model, state)
    sigma = s["tensor"][0]
    assert sigma[1, 1] == pytest.approx(-force_top / A, rel=1e-6)
    assert abs(sigma[0, 0]) < 1e-6 * abs(sigma[1, 1]) and abs(sigma[0, 1]) < 1e-6 * abs(sigma[1, 1])
    assert s["mean"][0] == pytest.approx(force_top / (2 * A), rel=1e-6)  # compression positive
    assert s["shear"][0] == pytest.approx(force_top / (2 * A), rel=1e-6)
    counts = fields.contact_counts(model, fields.slot_table(model, state))
    assert counts["free"][0] > 0 and counts["bonded"][0] == 0 and counts["bonded_fraction"][0] == 0.0


def test_damage_argument_is_checked(tmp_path):
    model, sim, state, control = bonded_scene("cpu")
    with pytest.raises(ValueError, match="one value per body"):
        write_vtk_snapshot(tmp_path, 0, 0.0, model, state, damage=np.zeros(3))


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "x.txt"
    atomic_write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]


def test_atomic_csv_keeps_old_table_when_a_row_fails(tmp_path):
    target = tmp_path / "t.csv"
    atomic_write_csv(target, [["a", "b"], [1, 2]])
    assert target.read_text().splitlines() == ["a,b", "1,2"]

    def rows():  # a table whose third row fails while it is being formatted
        yield ["a", "b"]
        yield [3, 4]
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write_csv(target, rows())
    assert target.read_text().splitlines() == ["a,b", "1,2"]
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_contact_line_across_the_periodic_seam_is_short():
    period = 10 * A
    b = ModelBuilder(periodic_x=(0.0, period))
    b.add_body(rect(period - 0.5 * A, 0, A, A), velocity=(0.05, 0.0))
    b.add_body(rect(0.5 * A - 2e-8, 0.1 * A, A, A), velocity=(-0.05, 0.0))
    b.set_domain(0, -3 * A, period, 3 * A)
    model, sim, state, control = make(b, "cpu", gamma=0.3, mu_p=0.5)
    sim.run(state, control, 5)  # still pressed together (they part, force-free, by step 19)
    q = state.body_q.numpy()
    assert abs(q[0, 0] - q[1, 0]) > 0.5 * period  # the centroids sit on both sides of the seam
    p = fields.pair_forces(model, state, "free")
    assert len(p["body_a"]) == 1
    length = np.hypot(*(p["end"] - p["start"])[0])
    assert length == pytest.approx(np.hypot(A, 0.1 * A), rel=0.01)
    # the only contact of body 0: the pair force is its whole contact force
    assert np.allclose(p["force"][0], state.body_f_last.numpy()[0, :2], rtol=1e-12, atol=0)
