"""The corrected contact law (conservative-law issue): bonds keep the segment they were made on,
bonds carry the contact length of their own face, free contacts a constant one, and the dampers
neither glue a separating pair nor push a sticking contact past Coulomb.

Each test here failed on the law before the fix (commit 3d20b56): the numbers in the comments
are what that code gave.
"""

import math

import numpy as np
import pytest
from scenes import rect

from gouge_warp.kernels.types import BreakMode
from gouge_warp.laws import ContactLaw
from gouge_warp.model import ContactOptions, ModelBuilder
from gouge_warp.simulator import Simulator

A = 20e-6  # m, side of the junction's blocks
HEAVY = 1e12  # kg/m^3: bodies that keep their imposed velocity
T_BOND, C_BOND, MU, KN = 300e6, 200e6, 0.5, 1e15
THETA = math.radians(30.0)  # slope of the lower body's face towards C


def triple_junction(device, velocity_a, t_bond=T_BOND, c_bond=C_BOND):
    """Three bonded blocks meeting at the origin, where the lower block B has a vertex between
    its face with A (horizontal, A on top-left) and its face with C (sloping down to the right
    by THETA). A's node at the origin is bonded to B on the horizontal face; B's other segment
    through the same point is closer to it in |gap| as soon as the A-B face is loaded."""
    drop = A * math.tan(THETA)
    lower_b = np.array([[-A, -A], [A, -A], [A, -drop], [0.0, 0.0], [-A, 0.0]])
    upper_a = np.array([[-A, 0.0], [0.0, 0.0], [0.0, A], [-A, A]])
    right_c = np.array([[0.0, 0.0], [A, -drop], [A, A], [0.0, A]])
    b = ModelBuilder()
    b.add_body(upper_a, density=HEAVY, velocity=velocity_a, name="A")
    b.add_body(lower_b, density=HEAVY, name="B")
    b.add_body(right_c, density=HEAVY, name="C")
    b.add_bonds([(0, 1), (1, 2), (0, 2)])
    law = ContactLaw(k_n=KN, k_t=KN, mu_p=MU, gamma=0.0, k_bond=KN, t_bond=t_bond, c_bond=c_bond, gap_ini=1e-10)
    model = b.finalize(law, device=device)
    return model, Simulator(model, dt=1e-9, check_interval=50), model.state(), model.control()


def interface_forces(model, state, i, j):
    """Normal (compression +) and tangential force between bodies i and j, N/m."""
    nb = np.repeat(model.node_body_np, model.slots)
    part = state.contacts.slot_partner.numpy()
    sel = ((nb == i) & (part == j)) | ((nb == j) & (part == i))
    return state.contacts.slot_fn.numpy()[sel].sum(), state.contacts.slot_ft.numpy()[sel].sum()


def bonds_off_their_segment(model, state) -> int:
    """Intact bonds whose contact this step lies on another segment than the one it was made on."""
    bond = state.contacts.candidate_bond.numpy()
    seg = state.contacts.candidate_segment.numpy()
    live = bond >= 0
    return int((seg[live] != model.bond_segment_np[bond[live]]).sum())


def pair_bonds(model, i, j):
    a, b = model.bond_body_a_np, model.bond_body_b_np
    return np.flatnonzero(((a == i) & (b == j)) | ((a == j) & (b == i)))


@pytest.mark.parametrize("v", [-0.1, -0.01])
def test_no_bond_changes_segment_under_a_normal_load(device, v):
    # before the fix: a bond of A's junction node sat on B's sloping face (1 bond at a time)
    model, sim, state, control = triple_junction(device, (0.0, v))
    off = 0
    for _ in range(400):
        sim.step(state, control)
        off = max(off, bonds_off_their_segment(model, state))
    assert state.bond_intact.numpy()[pair_bonds(model, 0, 1)].all()  # compressed, intact
    assert off == 0


def test_junction_breaks_in_tension_at_t_bond_times_its_face(device):
    """A pulled off B (and sheared along C): the A-B face carries T_bond x A at the break."""
    model, sim, state, control = triple_junction(device, (0.0, 0.1))
    ab = pair_bonds(model, 0, 1)
    peak, off = 0.0, 0
    for _ in range(20000):
        sim.step(state, control)
        off = max(off, bonds_off_their_segment(model, state))
        if not state.bond_intact.numpy()[ab].all():
            break
        peak = max(peak, -interface_forces(model, state, 0, 1)[0])
    else:
        raise AssertionError("the A-B bonds never broke")
    ev = state.breakage_events()
    mode = dict(zip(ev["bond"].tolist(), ev["mode"].tolist()))
    assert all(mode[int(k)] == BreakMode.TENSION for k in ab if int(k) in mode)
    assert off == 0
    assert peak == pytest.approx(T_BOND * A, rel=2e-3)


def test_junction_breaks_in_shear_at_c_bond_times_its_face(device):
    """A slid along B while pressed onto it (and pushed into C): C_bond A + mu N at the break."""
    model, sim, state, control = triple_junction(device, (-0.1, -0.02), t_bond=1e12)
    ab = pair_bonds(model, 0, 1)
    last = None
    for _ in range(20000):
        sim.step(state, control)
        if not state.bond_intact.numpy()[ab].all():
            break
        last = interface_forces(model, state, 0, 1)
    else:
        raise AssertionError("the A-B bonds never broke")
    n_force, t_force = last
    assert n_force > 0.1 * C_BOND * A
    assert abs(t_force) == pytest.approx(C_BOND * A + MU * n_force, rel=2e-3)
    ev = state.breakage_events()
    assert {int(m) for b, m in zip(ev["bond"], ev["mode"]) if b in ab} == {BreakMode.SHEAR}


def test_bond_contact_length_is_its_face_at_the_start(device):
    """Per pass, the bonds of a face add up to its length (both blocks' nodes: 2 x A)."""
    model, *_ = triple_junction(device, (0.0, 0.0))
    for i, j, length in [(0, 1, A), (1, 2, A / math.cos(THETA)), (0, 2, A)]:
        assert model.bond_lc_np[pair_bonds(model, i, j)].sum() == pytest.approx(2 * length, rel=1e-12)


# -- dampers -------------------------------------------------------------------------------------
def _separating_pair(device, gamma, v_apart, overlap=5e-9):
    b = ModelBuilder()
    b.add_body(rect(0, -A / 2, A, A), velocity=(0.0, -v_apart / 2))
    b.add_body(rect(0, A / 2 - overlap, A, A), velocity=(0.0, v_apart / 2))
    law = ContactLaw(k_n=KN, k_t=KN, mu_p=MU, gamma=gamma)
    model = b.finalize(law, device=device)
    return model, Simulator(model, dt_safety=0.2), model.state(), model.control()


def test_free_contact_never_pulls_a_separating_pair(device):
    # before the fix: the damper pulled, down to -215 N/m in the slots
    model, sim, state, control = _separating_pair(device, gamma=0.9, v_apart=2.0)
    pulls = []
    for _ in range(50):
        sim.step(state, control)
        pulls.append(state.contacts.slot_fn.numpy().min())
    assert min(pulls) >= 0.0


def test_sticking_contact_with_its_damper_stays_within_coulomb(device):
    """A block set sliding on another: on the first step the elastic spring is far below the cap
    (it starts from zero), but the tangential damper alone would exceed mu times the normal force."""
    # before the fix: |F_t| reached 38 mu F_n
    overlap = 5e-9
    b = ModelBuilder()
    b.add_body(rect(0, -A / 2, A, A), density=HEAVY)
    b.add_body(rect(0, A / 2 - overlap, A, A), velocity=(1.0, 0.0))
    law = ContactLaw(k_n=KN, k_t=KN, mu_p=MU, gamma=0.9)
    model = b.finalize(law, device=device)
    sim = Simulator(model, dt_safety=0.2)
    state, control = model.state(), model.control()
    worst = 0.0
    for _ in range(20):
        sim.step(state, control)
        fn, ft = state.contacts.slot_fn.numpy(), state.contacts.slot_ft.numpy()
        on = fn > 0
        worst = max(worst, float((np.abs(ft[on]) / (MU * fn[on])).max()))
    assert worst <= 1.0 + 1e-12


# -- a blunt corner on a wall: the wedge of the sides the contact length leaves out -------------

LS, LSIDE, ALPHA = 20e-6, 500e-6, math.radians(30.0)  # short edge, long sides and their slope, m, rad


def corner_polygon(y0=0.0):
    """A polygon whose lowest part is a short horizontal edge (LS, at height y0) between two long
    sides rising at ALPHA (CCW, m)."""
    run, rise = LSIDE * math.cos(ALPHA), LSIDE * math.sin(ALPHA)
    x1 = LS / 2 + run
    return np.array([[-LS / 2, 0.0], [LS / 2, 0.0], [x1, rise], [x1, rise + LS], [-x1, rise + LS], [-x1, rise]]) + [0, y0]


def corner_force(k, d):
    """Normal force (N/m) of the corner at overlap d (m), one pass: the two nodes' springs,
    k (LS / 2) d each, and the two sides' wedges, k int_0^{d / sin ALPHA} (d - u sin ALPHA) du
    = k d^2 / (2 sin ALPHA) each, while the wedge is shorter than half a side."""
    return k * LS * d + k * d**2 / math.sin(ALPHA)


def corner_energy(k, d):
    """The elastic energy (J/m) whose derivative is corner_force."""
    return 0.5 * k * LS * d**2 + k * d**3 / (3.0 * math.sin(ALPHA))


def test_blunt_corner_is_resisted_by_the_penetrating_parts_of_its_sides(device):
    """A corner-shaped wall driven into a block (undamped, frictionless): the force at overlap d
    is k LS d + k d^2 / sin ALPHA, the short edge plus the penetrating parts of the two long
    sides, whose length the facing rule leaves out (their far nodes do not see the block). Before
    the wedge only k LS d resisted: 5 x less at d = 2 LS here. This is how the stiff oedometer of
    the conservative-law issue stopped: a corner with a 0.28 um edge pushed ~14 x deeper than
    its sides justified."""
    k, v = 1e12, 5.0
    b = ModelBuilder()
    b.add_body(rect(0.0, -200e-6, 4 * LSIDE, 400e-6), density=HEAVY, name="block")
    b.add_wall(corner_polygon(1e-12), motion="velocity", velocity=(0.0, -v), name="corner")
    model = b.finalize(ContactLaw(k_n=k, k_t=k, mu_p=0.0, gamma=0.0), device=device,
                       options=ContactOptions(wall_node_spacing=1.0))
    sim = Simulator(model, dt=1e-9, check_interval=1000)  # 5 nm a step (the heavy block allows any)
    state, control = model.state(), model.control()
    nb = np.repeat(model.node_body_np, model.slots)
    mine = (nb == 1) & (state.contacts.slot_partner.numpy() >= -1)
    checked = []
    while len(checked) < 20:
        sim.run(state, control, 500)
        c = state.contacts
        on = mine & (c.slot_partner.numpy() == 0)
        if not on.any():
            continue
        d = -c.slot_gap.numpy()[on]
        assert on.sum() == 2 and d[0] == pytest.approx(d[1], rel=1e-9)
        checked.append(d[0])
        assert c.slot_fn.numpy()[on].sum() == pytest.approx(corner_force(k, d[0]), rel=1e-9)
    assert max(checked) > 2 * LS and max(checked) < 0.25 * LSIDE * math.sin(ALPHA)


@pytest.mark.parametrize("dt_safety, tolerance", [(0.7, 1e-3), (0.1, 5e-6)])
def test_blunt_corner_bouncing_deep_keeps_its_energy(device, dt_safety, tolerance):
    """Undamped and frictionless, the corner dropped on a wall at a speed that takes it ~2.5 x
    the short edge deep: kinetic plus elastic energy (springs and wedges, from the overlap) is
    the same after the impact as before it, to the integrator's error, which shrinks with the
    step (measured: 2.2e-4 at the default dt_safety 0.7, 6.5e-7 at 0.1): the wedge forces are
    the gradient of their energy (a force with a curl would leave an error that does not
    shrink). During the impact the staggered velocity of the integrator makes the sampled sum
    swing by O(dt) (7e-3 at dt_safety 0.1), not a gain."""
    k, v = 1e12, 25.0
    b = ModelBuilder()
    b.add_body(corner_polygon(1e-12), velocity=(0.0, -v), name="corner")
    b.add_wall(rect(0.0, -50e-6, 40 * LSIDE, 100e-6), name="wall")
    model = b.finalize(ContactLaw(k_n=k, k_t=k, mu_p=0.0, gamma=0.0), device=device,
                       options=ContactOptions(wall_node_spacing=1.0))
    sim = Simulator(model, dt_safety=dt_safety, check_interval=1000)
    state, control = model.state(), model.control()
    m = model.body_mass_np[0]
    e0 = 0.5 * m * v**2
    y_low = model.node_local_np[:2, 1].min()
    deepest, energies = 0.0, []
    for _ in range(100):
        sim.run(state, control, max(1, round(0.42 / dt_safety)))  # 100 samples over ~60 critical steps
        q, qd = state.body_q.numpy()[0], state.body_qd.numpy()[0]
        d = max(0.0, -(y_low + q[1]))
        deepest = max(deepest, d)
        kin = 0.5 * m * (qd[0] ** 2 + qd[1] ** 2) + 0.5 * model.body_inertia_np[0] * qd[2] ** 2
        energies.append(kin + corner_energy(k, d))
    assert abs(state.body_q.numpy()[0, 2]) < 1e-9  # it did not tip over its short edge
    assert deepest > 1.5 * LS and deepest < 0.25 * LSIDE * math.sin(ALPHA)
    assert state.body_qd.numpy()[0, 1] > 0  # it bounced off
    assert energies[-1] / e0 - 1.0 == pytest.approx(0.0, abs=tolerance)
    assert max(abs(e / e0 - 1.0) for e in energies) < 0.1
