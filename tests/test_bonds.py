"""Bonded Mohr-Coulomb law: breakage thresholds, permanence, event log, elasticity, damage."""

import numpy as np
import pytest
from scenes import rect

from gouge_warp.damage import DamageCounter
from gouge_warp.kernels.types import BreakMode
from gouge_warp.laws import ContactLaw
from gouge_warp.model import ModelBuilder
from gouge_warp.simulator import Simulator

A = 20e-6
HEAVY = 1e12  # kg/m^3: bodies that keep their imposed velocity (the contact forces barely move them)
T_BOND, C_BOND, MU, KN = 300e6, 200e6, 0.5, 1e15


def bonded_pair(device, velocity_b, k_bond=KN, gamma=0.0, t_bond=T_BOND, c_bond=C_BOND):
    b = ModelBuilder()
    b.add_body(rect(0, -A / 2, A, A), density=HEAVY)
    b.add_body(rect(0, A / 2, A, A), density=HEAVY, velocity=velocity_b)
    b.add_bonds([(0, 1)])
    law = ContactLaw(k_n=KN, k_t=KN, mu_p=MU, gamma=gamma, k_bond=k_bond, t_bond=t_bond, c_bond=c_bond,
                     gap_ini=1e-10)
    model = b.finalize(law, device=device)
    return model, Simulator(model, dt=1e-9, check_interval=50), model.state(), model.control()


def interface_forces(model, state, i=0, j=1):
    """Normal (compression +) and |tangential| force between bodies i and j, N/m."""
    nb = np.repeat(model.node_body_np, model.slots)
    part = state.contacts.slot_partner.numpy()
    sel = ((nb == i) & (part == j)) | ((nb == j) & (part == i))
    return state.contacts.slot_fn.numpy()[sel].sum(), abs(state.contacts.slot_ft.numpy()[sel].sum())


def run_until_break(model, sim, state, control, max_steps=20000):
    history = []
    for _ in range(max_steps):
        sim.step(state, control)
        if state.event_count.numpy()[0] > 0:
            return history
        history.append(interface_forces(model, state))
    raise AssertionError("the bond never broke")


def test_bonds_created_on_shared_face(device):
    model, *_ = bonded_pair(device, (0.0, 0.0))
    # two nodes of each block lie on the other's face
    assert model.n_bonds == 4
    assert np.all(np.abs(model.bond_gap0_np) <= 1e-10)


def test_tensile_break_at_t_bond_times_length(device):
    model, sim, state, control = bonded_pair(device, (0.0, 0.1))
    history = run_until_break(model, sim, state, control)
    peak = -min(f for f, _ in history)
    assert peak == pytest.approx(T_BOND * A, rel=2e-3)
    ev = state.breakage_events()
    assert len(ev["bond"]) == 4 and np.all(ev["mode"] == BreakMode.TENSION)


def test_shear_break_at_cohesion_plus_friction(device):
    vt, vn = 0.1, -0.02  # sheared while being pressed together
    model, sim, state, control = bonded_pair(device, (vt, vn))
    history = run_until_break(model, sim, state, control)
    n_force, t_force = history[-1]
    assert n_force > 0.1 * C_BOND * A  # a real normal load at failure
    assert t_force == pytest.approx(C_BOND * A + MU * n_force, rel=2e-3)
    # residual Coulomb stress right after the break
    sim.step(state, control)
    n_after, t_after = interface_forces(model, state)
    assert t_after == pytest.approx(MU * n_after, rel=1e-6)
    ev = state.breakage_events()
    assert np.all(ev["mode"] == BreakMode.SHEAR)


def test_no_break_under_compression_alone(device):
    model, sim, state, control = bonded_pair(device, (0.0, -0.1))
    sim.run(state, control, 10000)
    n_force, _ = interface_forces(model, state)
    assert n_force > 5 * T_BOND * A  # far above the tensile strength, in compression
    assert state.event_count.numpy()[0] == 0
    assert state.bond_intact.numpy().all()


def test_broken_bond_never_heals(device):
    model, sim, state, control = bonded_pair(device, (0.0, 0.1))
    run_until_break(model, sim, state, control)
    # bring the blocks back into contact, then pull again: compression only, no tension
    qd = state.body_qd.numpy().copy()
    qd[1, 1] = -0.1
    state.body_qd.assign(qd)
    forces = []
    for _ in range(6000):
        sim.step(state, control)
        forces.append(interface_forces(model, state)[0])
    qd = state.body_qd.numpy().copy()
    qd[1, 1] = 0.1
    state.body_qd.assign(qd)
    for _ in range(6000):
        sim.step(state, control)
        forces.append(interface_forces(model, state)[0])
    assert max(forces) > 0.5 * T_BOND * A  # they did touch again
    assert min(forces) >= 0.0  # and never pulled
    assert (state.contacts.slot_bond.numpy() < 0).all()
    assert not state.bond_intact.numpy().any()


def test_bonded_bar_elastic_stiffness(device):
    """A bar of bonded blocks, its end blocks pulled apart slowly: F = K_bar * elongation with
    K_bar = K_face / (n - 1) and K_face = 2 k_bond L (two passes)."""
    n, k_bond = 5, 0.5 * KN
    v = 0.01
    b = ModelBuilder()
    for i in range(n):
        end = i in (0, n - 1)
        b.add_body(rect(i * A, 0, A, A), density=HEAVY if end else 2700.0,
                   velocity=((-v / 2 if i == 0 else v / 2) if end else 0.0, 0.0))
    b.add_bonds([(i, i + 1) for i in range(n - 1)])
    law = ContactLaw(k_n=KN, k_t=KN, mu_p=MU, gamma=0.3, k_bond=k_bond, t_bond=T_BOND, c_bond=C_BOND,
                     gap_ini=1e-10)
    model = b.finalize(law, device=device)
    sim = Simulator(model, dt_safety=0.5)
    state, control = model.state(), model.control()
    steps = 20000
    sim.run(state, control, steps)
    assert state.event_count.numpy()[0] == 0  # elastic: the stress stays far below the strength
    q = state.body_q.numpy()
    elongation = (q[-1, 0] - q[0, 0]) - (n - 1) * A
    force = -interface_forces(model, state, n // 2, n // 2 + 1)[0]
    k_bar = 2 * k_bond * A / (n - 1)
    assert force == pytest.approx(k_bar * elongation, rel=1e-2)


def test_bonded_grain_at_rest_stays_exactly_at_rest(device):
    """A 3 x 3 block split into bonded cells: no load, no motion, to the last bit."""
    b = ModelBuilder()
    for i in range(3):
        for j in range(3):
            b.add_body(rect(i * A, j * A, A, A), grain=0)
    pairs = [(3 * i + j, 3 * (i + 1) + j) for i in range(2) for j in range(3)] + [
        (3 * i + j, 3 * i + j + 1) for i in range(3) for j in range(2)]
    b.add_bonds(pairs)
    law = ContactLaw(k_n=KN, k_t=KN, k_bond=KN, t_bond=T_BOND, c_bond=C_BOND, gap_ini=1e-10)
    model = b.finalize(law, device=device)
    sim = Simulator(model)
    state, control = model.state(), model.control()
    q0 = state.body_q.numpy().copy()
    sim.run(state, control, 1000)
    assert np.array_equal(state.body_q.numpy(), q0)
    assert not state.body_qd.numpy().any()
    assert state.bond_intact.numpy().all()
    assert model.n_bonds == 12 * 4


@pytest.mark.parametrize("seed", [0, 1])
def test_a_tessellated_disc_bonds_every_face_at_both_ends_from_both_sides(device, seed):
    """The quick Brazilian disc's Voronoi subgrains meet at triple junctions at every angle. With
    nodes at the vertices only, each face two neighbours share is bonded by its two end nodes on
    either side: four bonds a pair, none missing. A narrowphase prototype that tested "is P inside
    its partner" also at the first step, when the bonds are made, lost 19 of the 4580 bonds (nodes
    on triple junctions), and the disc broke at half its strength; this test fails on it
    (docs/model.md, "Jumps at a partner's corner")."""
    from collections import Counter

    from gouge_warp.scenarios.brazilian import BrazilianScene
    from gouge_warp.scenarios.runner import Runner

    scene = BrazilianScene(BrazilianScene.configure("quick", None, dict(device=device, seed=seed)))
    Runner(scene).build()
    m = scene.model
    assert len(m.bonds_missing) == 0 and m.n_bond_pairs > 1000
    per_side = Counter(zip(m.node_body_np[m.bond_node_np].tolist(), m.bond_partner_np.tolist()))
    for a, b in m.bond_pairs_np.tolist():
        assert (per_side.get((a, b), 0), per_side.get((b, a), 0)) == (2, 2), (a, b)
    assert m.n_bonds == 4 * m.n_bond_pairs


def test_damage_hand_built_case(device):
    """Three blocks in a row, bonded A-B and B-C; break A-B in tension."""
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A), density=HEAVY, velocity=(-0.1, 0.0), grain=0)
    b.add_body(rect(A, 0, A, A), density=HEAVY, grain=0)
    b.add_body(rect(2 * A, 0, A, A), density=HEAVY, grain=1)
    b.add_bonds([(0, 1), (1, 2)])
    law = ContactLaw(k_n=KN, k_t=KN, k_bond=KN, t_bond=T_BOND, c_bond=C_BOND, gap_ini=1e-10, gamma=0.0)
    model = b.finalize(law, device=device)
    sim = Simulator(model, dt=1e-9)
    state, control = model.state(), model.control()
    dmg = DamageCounter(model)
    assert np.allclose(dmg.subgrain(state), 0.0)
    assert dmg.sample(state) == 0.0
    sim.run(state, control, 4000)
    d = dmg.subgrain(state)
    assert np.allclose(d, [1.0, 0.5, 0.0])
    assert dmg.sample(state) == pytest.approx(0.5)
    assert dmg.grain(state) == pytest.approx({0: 0.75, 1: 0.0})
    dmg.reset(state)
    assert dmg.sample(state, relative=True) == 0.0


def test_bond_table_is_in_a_canonical_order_and_the_same_on_every_build(device):
    """The bond table is sorted by node, then partner, and a second finalize of the same scene
    gives the same table and fingerprint: a resume rebuilds the model and checks it against the
    checkpoint's (on CUDA a node's slots come in the grid build's atomic order, which used to
    reorder the table and made a bonded run's checkpoint unresumable on a GPU)."""
    from gouge_warp.io.checkpoint import model_fingerprint

    def build():
        b = ModelBuilder()
        for i in range(3):
            for j in range(3):
                b.add_body(rect(i * A, j * A, A, A), grain=0)
        b.add_bonds([(3 * i + j, 3 * (i + 1) + j) for i in range(2) for j in range(3)] + [
            (3 * i + j, 3 * i + j + 1) for i in range(3) for j in range(2)])
        law = ContactLaw(k_n=KN, k_t=KN, k_bond=KN, t_bond=T_BOND, c_bond=C_BOND, gap_ini=1e-10)
        return b.finalize(law, device=device)

    m1, m2 = build(), build()
    key = m1.bond_node_np.astype(np.int64) * m1.n_bodies + m1.bond_partner_np
    assert np.all(np.diff(key) > 0)
    for name in ("bond_node_np", "bond_partner_np", "bond_segment_np", "bond_lc_np", "bond_gap0_np", "bond_xi0_np"):
        assert np.array_equal(getattr(m1, name), getattr(m2, name)), name
    assert model_fingerprint(m1) == model_fingerprint(m2)
