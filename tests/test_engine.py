"""Engine checks: free motion, conservation, periodic seam, contact history, buffers, precision."""

import math

import numpy as np
import pytest
from scenes import elastic_energy, kinetic_energy, make, momentum, ngon, random_packing, rect

from gouge_warp.errors import BufferOverflowError, GeometryError
from gouge_warp.laws import ContactLaw
from gouge_warp.model import ContactOptions, ModelBuilder, polygon_properties
from gouge_warp.simulator import Simulator

A = 20e-6


def test_polygon_mass_properties_exact():
    w, h = 3.0, 2.0
    area, c, j = polygon_properties(rect(5.0, -1.0, w, h))
    assert area == pytest.approx(w * h, rel=1e-14)
    assert np.allclose(c, [5.0, -1.0], atol=1e-13)
    assert j == pytest.approx(w * h * (w * w + h * h) / 12, rel=1e-13)
    # regular hexagon: J = 5 sqrt(3) / 8 r^4
    area, _, j = polygon_properties(ngon(0, 0, 1.0, 6))
    assert area == pytest.approx(1.5 * math.sqrt(3), rel=1e-14)
    assert j == pytest.approx(5 * math.sqrt(3) / 8, rel=1e-13)


def test_free_translation_and_rotation(device):
    b = ModelBuilder()
    b.add_body(ngon(0, 0, A, 5), velocity=(0.3, -0.2), angular_velocity=1e4)
    model, sim, state, control = make(b, device)
    q0 = state.body_q.numpy()[0].copy()
    e0 = kinetic_energy(model, state)
    n = 500
    sim.run(state, control, n)
    t = n * sim.dt
    q = state.body_q.numpy()[0]
    assert np.allclose(q, q0 + np.array([0.3, -0.2, 1e4]) * t, rtol=1e-12, atol=1e-18)
    assert kinetic_energy(model, state) == e0


def test_undamped_collisions_conserve_energy(device):
    """gamma = 0, mu = 0: the energy error is bounded and shrinks with dt (symplectic Euler)."""
    errors = []
    for safety in (0.2, 0.1):
        b = random_packing(4, A, seed=3, speed=1.0, box=True)
        model, sim, state, control = make(b, device, dt_safety=safety, gamma=0.0, mu_p=0.0)
        e0 = kinetic_energy(model, state) + elastic_energy(model, state)
        worst = 0.0
        steps = int(round(4000 * 0.2 / safety))
        for _ in range(20):
            sim.run(state, control, steps // 20)
            e = kinetic_energy(model, state) + elastic_energy(model, state)
            worst = max(worst, abs(e - e0) / e0)
        errors.append(worst)
    assert errors[0] < 0.02
    assert errors[1] < errors[0]


def test_momentum_conserved_in_dense_packing(device):
    b = random_packing(6, A, seed=1, jitter=0.05, speed=0.5)
    centre = np.mean([s.vertices.mean(0) for s in b.bodies], axis=0)
    for s in b.bodies:  # an implosion: everything is pressed together
        c = s.vertices.mean(0)
        s.velocity = tuple(s.velocity[:2] - 1e5 * (c - centre)) + (s.velocity[2],)
    model, sim, state, control = make(b, device, gamma=0.3, mu_p=0.5)
    p0 = momentum(model, state)
    scale = (model.body_mass_np * np.abs(state.body_qd.numpy()[:, :2]).sum(1)).sum()
    most = 0
    for _ in range(20):
        sim.run(state, control, 300)
        most = max(most, int((state.contacts.slot_lc.numpy() > 0).sum()))
    assert most > 50  # there were many contacts
    assert np.abs(momentum(model, state) - p0).max() < 1e-12 * scale


def _pair_forces(device, x_shift):
    L = 10 * A
    b = ModelBuilder(periodic_x=(0.0, L))
    b.add_body(rect(x_shift - 0.5 * A, 0, A, A, 0.003), velocity=(0.05, 0.01))
    b.add_body(rect(x_shift + 0.5 * A - 2e-8, 0.1 * A, A, A, -0.002), velocity=(-0.05, 0.0))
    b.set_domain(0, -3 * A, L, 3 * A)
    model, sim, state, control = make(b, device, gamma=0.3, mu_p=0.5)
    forces = []
    for _ in range(40):
        sim.run(state, control, 5)
        forces.append(state.body_f_last.numpy().copy())
    q = state.body_q.numpy()
    rel = q[1, :2] - q[0, :2]
    rel[0] -= L * np.round(rel[0] / L)
    return np.array(forces), rel, q[:, 2]


def test_contact_across_periodic_seam_matches_interior(device):
    f_mid, rel_mid, th_mid = _pair_forces(device, 5 * A)
    f_seam, rel_seam, th_seam = _pair_forces(device, 0.0)
    scale = np.abs(f_mid).max()
    assert scale > 0
    assert np.allclose(f_seam, f_mid, rtol=0, atol=1e-9 * scale)
    assert np.allclose(rel_seam, rel_mid, rtol=0, atol=1e-12 * A)
    assert np.allclose(th_seam, th_mid, atol=1e-12)


def test_tangential_history_survives_segment_change(device):
    """A heavy block slides at constant speed over a wall made of many short segments: the
    tangential gap of a node keeps growing as it moves from one wall segment to the next."""
    v = 2.0
    b = ModelBuilder()
    b.add_body(rect(0, A / 2 - 1e-7, A, A), velocity=(v, 0.0), density=1e12)
    b.add_wall(rect(0, -A / 2, 50 * A, A))
    # soft tangential spring and high friction: the contact sticks (no Coulomb cap) throughout
    law = ContactLaw(k_n=1e15, k_t=1e14, mu_p=10.0, gamma=0.0)
    opts = ContactOptions(wall_node_spacing=A / 20)
    model, _, state, control = make(b, device, dt_safety=0.5, law=law, options=opts)
    sim = Simulator(model, dt=2e-9)  # the heavy block's own estimate is far too coarse for the motion
    node = model.body_node_start_np[0]  # bottom-left corner of the block
    slots = slice(node * model.slots, (node + 1) * model.slots)
    seg0 = None
    changes = 0
    steps = 0
    for _ in range(60):
        sim.run(state, control, 20)
        steps += 20
        part = state.contacts.slot_partner.numpy()[slots]
        k = int(np.flatnonzero(part == 1)[0])
        seg = int(state.contacts.candidate_segment.numpy()[slots][k])
        changes += seg0 is not None and seg != seg0
        seg0 = seg
        dt_gap = state.contacts.slot_tangential.numpy()[slots][k]
        vx = state.body_qd.numpy()[0, 0]
        # (the wall top runs right to left, so the gap is negative along its tangent)
        assert abs(dt_gap) == pytest.approx(0.5 * (v + vx) * steps * sim.dt, rel=1e-3)
    assert changes >= 2


def test_slot_overflow_raises(device):
    b = ModelBuilder()
    # the top block's corner sits on the junction of two blocks: one node, two partners
    b.add_body(rect(-A / 2, 0, A, A))
    b.add_body(rect(A / 2, 0, A, A))
    b.add_body(rect(A / 2, A - 1e-9, A, A))
    opts = ContactOptions(slots_per_node=1)
    model, sim, state, control = make(b, device, options=opts)
    with pytest.raises(BufferOverflowError, match="slots_per_node"):
        sim.run(state, control, 5)


def test_cell_overflow_raises(device):
    b = random_packing(5, A, seed=0, jitter=0.0, speed=0.0)
    opts = ContactOptions(cell_capacity=4)
    with pytest.raises(BufferOverflowError, match="cell_capacity") as err:
        model, sim, state, control = make(b, device, options=opts)
        sim.run(state, control, 5)
    assert "outside the grid" not in str(err.value)  # every body is inside: the capacity is the fix


def test_cell_overflow_names_the_bodies_that_left_the_grid(device):
    """Bodies outside the grid's domain are clamped into its edge cells: the overflow they cause
    names them and the domain, not only the capacity (the only hint above, when none left)."""
    b = random_packing(5, A, seed=0, jitter=0.0, speed=0.0)
    b.set_domain(0.0, 0.0, 4 * A, 4 * A)  # the lattice spans 11 A: most centres lie outside
    model, sim, state, control = make(b, device, options=ContactOptions(cell_capacity=16))
    outside = model.bodies_outside_grid(state.body_q.numpy())
    q = state.body_q.numpy()
    edge = model.nx * model.cell_size
    assert np.array_equal(outside, np.flatnonzero((q[:, 0] > edge) | (q[:, 1] > edge)))
    with pytest.raises(BufferOverflowError, match=rf"{len(outside)} bodies \(first: body {outside[0]}\) lie outside "
                       r"the grid's extent x \[0, 8e-05\] m, y \[0, 8e-05\] m.*larger domain"):
        sim.run(state, control, 5)


def _far_overlap(device, precision, x0):
    b = ModelBuilder()
    b.add_body(rect(x0, x0, A, A))
    b.add_body(rect(x0, x0 + A - 1e-9, A, A))
    model = b.finalize(ContactLaw(k_n=1e15, k_t=1e15), device=device, precision=precision)
    from gouge_warp.detection import detect_contacts

    cand = detect_contacts(model)
    gaps = cand["gap"][cand["partner"] >= 0]
    return gaps


@pytest.mark.parametrize("x0", [3e-3, 1e-2])
def test_nm_overlap_far_from_origin_float64(device, x0):
    gaps = _far_overlap(device, "float64", x0)
    contact = gaps[gaps < 0]
    assert len(contact) >= 2
    assert np.all(np.abs(contact + 1e-9) < 0.01 * 1e-9)


def test_nm_overlap_far_from_origin_float32_fails(device):
    """The failure float64 avoids: float32 spacing at 1e-2 m is ~1e-9 m, so a 1 nm overlap is lost."""
    gaps = _far_overlap(device, "float32", 1e-2)
    err = np.abs(gaps[np.abs(gaps) < 1e-7] + 1e-9).max() if np.any(np.abs(gaps) < 1e-7) else np.inf
    assert err > 0.01 * 1e-9


def test_builder_rejects_large_free_body_in_periodic_domain():
    b = ModelBuilder(periodic_x=(0.0, 3 * A))
    b.add_body(rect(0, 0, 2 * A, A))
    with pytest.raises(GeometryError, match="half the period"):
        b.finalize(ContactLaw(), device="cpu")
