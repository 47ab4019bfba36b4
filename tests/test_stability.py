"""Stability on hard cases: time step against the estimate, blow-ups, initial overlaps, fast
impacts, slivers, breakage cascades, the periodic seam at speed, run folders after a failure,
and (slow, ``-m slow``) a 1e6-step run.

The energy tests use no xfail: the undamped checks that failed before the conservative law
(bonds on their own segment, fixed contact lengths, a total tangential gap for bonds) pass.
"""

import functools
import math
import os
import re
import time

import numpy as np
import pytest
import shapely
from scenes import elastic_energy, kinetic_energy, make, momentum, random_packing, rect
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from gouge_warp.config import Param
from gouge_warp.errors import BufferOverflowError, InstabilityError
from gouge_warp.geometry.presets import brazilian_sample
from gouge_warp.geometry.teeth import ToothProfile, toothed_block
from gouge_warp.io.checkpoint import checkpoint_path, latest_checkpoint, load_checkpoint, restore, save_checkpoint
from gouge_warp.laws import ContactLaw
from gouge_warp.model import ContactOptions, ModelBuilder
from gouge_warp.detection import check_initial_overlaps
from gouge_warp.scenarios.base import Observable, Phase, Scene
from gouge_warp.scenarios.runner import run_scene
from gouge_warp.simulator import Simulator

A = 20e-6
KN = 1e15
STRONG = 1e12  # Pa: bonds that never break in these tests


def bonded_pair(device, gamma=0.0):
    """Two bonded blocks vibrating against each other: a contact that lasts the whole run."""
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A), velocity=(0.0, 0.1), name="lower block")
    b.add_body(rect(0, A, A, A), velocity=(0.05, -0.1), name="upper block")
    b.add_bonds([(0, 1)])
    law = ContactLaw(k_n=KN, k_t=KN, k_bond=KN, t_bond=STRONG, c_bond=STRONG, gamma=gamma, gap_ini=1e-10)
    return b.finalize(law, device=device)


def total_energy(model, state):
    return kinetic_energy(model, state) + elastic_energy(model, state)


def step_in_message(err) -> int:
    return int(re.search(r"at step (\d+)", str(err)).group(1))


# -- time step -----------------------------------------------------------------------------------
def test_dt_above_the_critical_estimate_is_refused_before_the_run(device):
    model = bonded_pair(device)
    dtc = model.dt_critical
    with pytest.raises(ValueError, match=r"exceeds the critical time step estimate .*set by (lower|upper) block"):
        Simulator(model, dt=1.01 * dtc)
    with pytest.raises(ValueError, match=r"dt_safety must be in \(0, 1\]"):
        Simulator(model, dt_safety=1.5)
    sim = Simulator(model)
    assert sim.dt == pytest.approx(sim.dt_safety * dtc) and sim.dt <= dtc  # the stated default fraction
    state, control = model.state(), model.control()
    with pytest.raises(ValueError, match="critical time step estimate"):
        sim.step(state, control, dt=2 * dtc)
    with pytest.raises(ValueError, match="critical time step estimate"):
        sim.run(state, control, 10, dt=2 * dtc)
    assert state.step == 0  # refused before anything ran


def test_blow_up_stops_within_one_check_interval_naming_body_step_and_cause(device):
    """dt far above the true limit (as if the estimate were wrong): the vibration of a bonded
    pair grows without bound; the run stops at the first status check after it."""
    model = bonded_pair(device)
    interval = 200
    sim = Simulator(model, check_interval=interval)
    sim.dt = 5.0 * model.dt_critical  # bypasses validate_dt on purpose
    state, control = model.state(), model.control()
    pattern = r"(lower|upper) block \(body [01]\).* at step \d+.*Likely causes: dt"
    with pytest.raises(InstabilityError, match=pattern) as err:
        sim.run(state, control, 20000)
    bad = step_in_message(err.value)
    assert state.step <= bad + interval  # stopped within one check interval of the event
    assert state.step < 20000


@pytest.mark.parametrize("kind, what", [("nan", "non-finite"), ("runaway", "displacement above")])
def test_non_finite_or_runaway_body_is_named_with_its_step(device, kind, what):
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A), name="grain a")
    b.add_body(rect(5 * A, 0, A, A), name="victim")
    b.add_body(rect(10 * A, 0, A, A), name="grain c")
    model, _, state, control = make(b, device)
    sim = Simulator(model, dt_safety=0.5, check_interval=50)
    sim.run(state, control, 100)
    qd = state.body_qd.numpy().copy()
    qd[1, 0] = np.nan if kind == "nan" else 10 * model.runaway_step / sim.dt
    state.body_qd.assign(qd)
    # the step is 100 or 101: the integrate kernel reads the step counter that its body-0 thread advances
    with pytest.raises(InstabilityError, match=rf"victim \(body 1\) showed (a|an) {what}.* at step 10[01]\b"):
        sim.run(state, control, 1000)
    assert state.step == 150


def test_last_checkpoint_survives_a_blow_up(device, tmp_path):
    model = bonded_pair(device)
    sim = Simulator(model, check_interval=50)
    state, control = model.state(), model.control()
    sim.run(state, control, 200)
    path = save_checkpoint(checkpoint_path(tmp_path, state.step), model, state, control, {"note": "good"}, dt=sim.dt)
    before = path.read_bytes()
    q_good = state.body_q.numpy().copy()
    bad = Simulator(model, check_interval=50)
    bad.dt = 5.0 * model.dt_critical
    with pytest.raises(InstabilityError):
        bad.run(state, control, 5000)
    assert path.read_bytes() == before
    assert latest_checkpoint(tmp_path) == path
    fresh = model.state()
    extra = restore(model, fresh, model.control(), load_checkpoint(path))
    assert extra == {"note": "good"} and fresh.step == 200
    assert np.array_equal(fresh.body_q.numpy(), q_good)
    sim.run(fresh, control, 1000)  # and the run goes on from it at a sound dt
    assert np.isfinite(fresh.body_q.numpy()).all()


# -- initial overlaps ------------------------------------------------------------------------------
def _overlapping_pair(device, overlap, bonded=False):
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A), name="left grain")
    b.add_body(rect(A - overlap, 0.2 * A, A, A), name="right grain")
    b.add_body(rect(5 * A, 0, A, A), name="far grain")
    law = ContactLaw(k_n=KN, k_t=KN)
    if bonded:
        b.add_bonds([(0, 1)])
        law = ContactLaw(k_n=KN, k_t=KN, k_bond=KN, t_bond=STRONG, c_bond=STRONG, gap_ini=1.01 * overlap)
    return b.finalize(law, device=device)


@pytest.mark.parametrize("fraction", [0.02, 0.1, 0.25, 0.5])
def test_check_initial_overlaps_names_the_pair(device, fraction):
    model = _overlapping_pair(device, fraction * A)
    found = check_initial_overlaps(model)
    assert [(a, b) for a, b, _ in found] == [("left grain", "right grain")]
    assert -fraction * A * (1 + 1e-9) <= found[0][2] < -0.5 * fraction * A  # a depth estimate
    assert check_initial_overlaps(_overlapping_pair(device, 0.002 * A)) == []  # below the 1 % tolerance
    assert check_initial_overlaps(_overlapping_pair(device, 0.02 * A, bonded=True)) == []  # a bond's reference gap


def test_check_initial_overlaps_sees_a_body_inside_another(device):
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A), name="host")
    b.add_body(rect(0, 0, 0.3 * A, 0.3 * A), name="inside")
    b.add_body(rect(5 * A, 0, A, A), name="far grain")
    model = b.finalize(ContactLaw(k_n=KN, k_t=KN), device=device)
    assert [(a, b) for a, b, _ in check_initial_overlaps(model)] == [("host", "inside")]


@pytest.mark.parametrize("fraction", [0.01, 0.05, 0.25, 0.5])
def test_initial_overlap_never_explodes(device, fraction):
    """Whatever its depth, a run started from an overlap (which the scenes refuse at build time)
    does not shoot the bodies apart: at most the spring energy of the overlap becomes motion."""
    overlap = fraction * A
    model = _overlapping_pair(device, overlap)
    sim = Simulator(model, check_interval=50)
    state, control = model.state(), model.control()
    sim.run(state, control, 3000)
    assert np.isfinite(state.body_q.numpy()).all()
    spring = KN * overlap**2 * A  # both passes of a face of length A pressed in by the full overlap
    assert kinetic_energy(model, state) <= spring
    if overlap < 0.5 * getattr(model, "new_contact_limit", 0.0):  # shallow enough to be a contact: pushed out
        q = state.body_q.numpy()
        assert q[1, 0] - q[0, 0] > A


# -- fast impacts --------------------------------------------------------------------------------
def _tooth_wall():
    prof = ToothProfile(tooth_height=A, tooth_spacing=4 * A, tooth_base_width=2 * A, tooth_tip_width=0.0)
    return toothed_block(prof, x0=-4 * A, period_length=8 * A, base_y=0.0, facing="up", block_thickness=A,
                         tooth_centre=0.0)


def _drop_onto(polygon, x, y, clearance=2e-7):
    """polygon moved so that its lowest vertex is ``clearance`` above (x, y)."""
    low = polygon[np.argmin(polygon[:, 1])]
    return polygon + [x - low[0], y + clearance - low[1]]


SQUARE = rect(0, 0, A, A)
IMPACTS = {
    # name: (target polygon, projectile polygon); the wall's top is y = 0, the tooth's tip (0, A)
    "face on wall": (rect(0, -A, 20 * A, 2 * A), _drop_onto(SQUARE, 0.0, 0.0)),
    "corner on wall": (rect(0, -A, 20 * A, 2 * A), _drop_onto(rect(0, 0, A, A, math.pi / 4 + 0.1), 0.0, 0.0)),
    "face on tooth tip": (_tooth_wall(), _drop_onto(SQUARE, 0.2 * A, A)),
    "corner on tooth tip": (_tooth_wall(), _drop_onto(rect(0, 0, A, A, math.pi / 4), 0.05 * A, A)),
    "corner on tooth flank": (_tooth_wall(), _drop_onto(rect(0, 0, A, A, math.pi / 4 - 0.3), 0.5 * A, 0.5 * A)),
}


def _surface_below(target, x):
    """Height of the target's top surface at x (m)."""
    return shapely.Polygon(target).intersection(shapely.LineString([(x, -1.0), (x, 1.0)])).bounds[3]


def _impact(device, target, projectile, velocity, gamma, mu, dt_safety=0.2):
    b = ModelBuilder()
    b.add_body(projectile, velocity=velocity, name="projectile")
    b.add_wall(target, name="target")
    return make(b, device, dt_safety=dt_safety, gamma=gamma, mu_p=mu)


@pytest.mark.parametrize("gamma, mu", [(0.0, 0.0), (0.3, 0.5)])
@pytest.mark.parametrize("case", list(IMPACTS))
def test_fast_impact_bounces_without_tunnelling_or_energy_gain(device, case, gamma, mu):
    target, projectile = IMPACTS[case]
    assert shapely.Polygon(target).distance(shapely.Polygon(projectile)) > 1e-7  # no overlap to start with
    # Undamped, the energy error is the integrator's at the impact (the contact stiffness
    # switches on mid-step), O(dt^2): a square's face on the wall gains 1.1 % at dt_safety 0.4,
    # 0.34 % at 0.2, -0.02 % at 0.1. So the energy check runs at 0.1.
    dt_safety = 0.1 if gamma == 0.0 and mu == 0.0 else 0.2
    model, sim, state, control = _impact(device, target, projectile, (0.0, -100.0), gamma, mu, dt_safety)
    e0 = kinetic_energy(model, state)
    sim.run(state, control, int(2000 * 0.2 / dt_safety))  # ~0.6 us: in, bounce, out
    q = state.body_q.numpy()
    final = shapely.Polygon(model.body_vertices_world(q)[0])
    # no tunnelling: at most a contact-sized overlap (it may have bounced onto a neighbouring
    # tooth) and the centroid on the side it came from
    assert final.intersection(shapely.Polygon(target)).area < 1e-3 * A * A
    assert q[0, 1] > _surface_below(target, q[0, 0])
    assert -float(state.min_gap.numpy()[0]) > 1e-8  # there was a real contact
    e1 = kinetic_energy(model, state)
    if gamma == 0.0 and mu == 0.0:
        assert e1 == pytest.approx(e0, rel=2e-3)
    else:
        assert e1 < e0


@pytest.mark.parametrize("tilt", [1e-4, 1e-3, 1e-2, 3e-2])
def test_a_slightly_tilted_landing_keeps_its_energy(device, tilt):
    """The face-on-wall impact with the square turned by a small tilt (rad), undamped and
    frictionless. With the law before 2026-12-22 it gained 14 to 48 % at dt_safety 0.05 and as
    much at 0.2: a wall node just inside the square's corner lost the shallow side it was on to
    the facing test and its contact jumped to the deep bottom (benchmarks/tilted_landing.py,
    docs/model.md "Jumps at a partner's corner"). A law with a potential loses or gains only the
    integrator's error, which shrinks with dt: within 0.5 % at dt_safety 0.05."""
    b = ModelBuilder()
    b.add_body(_drop_onto(rect(0, 0, A, A, tilt), 0.0, 0.0), velocity=(0.0, -100.0), name="projectile")
    b.add_wall(IMPACTS["face on wall"][0], name="target")
    model, sim, state, control = make(b, device, dt_safety=0.05, gamma=0.0, mu_p=0.0)
    e0 = kinetic_energy(model, state)
    sim.run(state, control, int(1200 * 0.7 / 0.05))  # in, bounce and out (~0.6 us)
    assert -float(state.min_gap.numpy()[0]) > 1e-8  # there was a real contact
    assert not state.contacts.slot_fn.numpy().any()  # and it is over
    assert kinetic_energy(model, state) == pytest.approx(e0, rel=5e-3)


def _into_tooth_root(offset, tilt, clearance=2e-7):
    """A square turned by pi/4 + tilt (rad), its lowest corner ``offset`` (m) beside the right
    root of the tooth wall (at (A, 0); negative: over the flank) and lifted until it is
    ``clearance`` clear of the wall."""
    wall = shapely.Polygon(_tooth_wall())
    square = rect(0, 0, A, A, math.pi / 4 + tilt)
    square = square + np.array([A + offset, clearance]) - square[np.argmin(square[:, 1])]
    while wall.distance(shapely.Polygon(square)) < clearance:
        square = square + [0.0, 0.05 * clearance]
    return square


@pytest.mark.parametrize("offset, tilt", [(-1e-5 * A, 0.0), (-1e-3 * A, 0.0), (-1e-3 * A, -0.05)])
def test_a_corner_driven_into_a_tooth_root_is_resisted_and_keeps_its_energy(device, offset, tilt):
    """A square's corner landing just beside a tooth root (a concave corner of the wall), undamped
    and frictionless. Below a concave corner, in the wedge between its two sides' normals, a node
    projects on neither side: before the vertex candidate (docs/model.md "Concave corners") the
    corner sank there 5-6 um deep with no force, and its whole overlap came back at once when it
    left the wedge (KE x2.8 after the bounce, at every dt_safety). Now it is pushed out of V along
    V - P: no projectile vertex lies inside the wall uncontacted by more than a step's entry, and
    the energy error is the integrator's (0.3 % or less at dt_safety 0.05 in these cases)."""
    target = _tooth_wall()
    b = ModelBuilder()
    b.add_body(_into_tooth_root(offset, tilt), velocity=(0.0, -100.0), name="projectile")
    b.add_wall(target, name="target")
    model, sim, state, control = make(b, device, dt_safety=0.05, gamma=0.0, mu_p=0.0)
    e0 = kinetic_energy(model, state)
    wall, slots = shapely.Polygon(target), model.slots
    deepest_uncontacted = 0.0
    for _ in range(int(1600 * 0.7 / 0.05) // 10):  # in, bounce and out (~0.8 us)
        sim.run(state, control, 10)
        partner, gap = state.contacts.slot_partner.numpy(), state.contacts.candidate_gap.numpy()
        touching = {int(s) // slots for s in np.flatnonzero((partner == 1) & (gap < 0))}
        for i, v in enumerate(model.body_vertices_world(state.body_q.numpy())[0]):  # (node i is vertex i)
            if i not in touching and wall.contains(shapely.Point(v)):
                deepest_uncontacted = max(deepest_uncontacted, wall.exterior.distance(shapely.Point(v)))
    assert -float(state.min_gap.numpy()[0]) > 1e-8  # there was a real contact
    assert not state.contacts.slot_fn.numpy().any()  # and it is over
    assert deepest_uncontacted < 1e-7  # (before the fix: 4.7e-6 to 6.1e-6 m)
    assert kinetic_energy(model, state) == pytest.approx(e0, rel=5e-3)


@pytest.mark.parametrize("case", ["face on wall", "corner on tooth tip"])
def test_impact_too_fast_to_resolve_stops_instead_of_tunnelling(device, case):
    target, projectile = IMPACTS[case]
    model, sim, state, control = _impact(device, target, projectile, (0.0, -3000.0), 0.3, 0.5)
    sim = Simulator(model, dt_safety=0.2, check_interval=20)
    with pytest.raises(InstabilityError, match=r"(projectile|target) \(body [01]\).*(overlap exceeded|displacement)"):
        sim.run(state, control, 2000)
    assert state.step <= 40


# -- slivers ---------------------------------------------------------------------------------------
def _sliver_stack(device, thickness, with_sliver=True):
    b = ModelBuilder()
    b.add_body(rect(0, -A / 2, A, A), velocity=(0, 1.0), name="lower block")
    if with_sliver:
        b.add_body(rect(0.1 * A, thickness / 2, A, thickness), name="sliver")
    b.add_body(rect(0.05 * A, thickness + A / 2 + 1e-9, A, A), velocity=(0, -1.0), name="upper block")
    b.add_bonds([(0, 1), (1, 2)] if with_sliver else [(0, 1)])
    law = ContactLaw(k_n=KN, k_t=KN, k_bond=KN, t_bond=STRONG, c_bond=STRONG, gamma=0.0, gap_ini=2e-9)
    return b.finalize(law, device=device)


def test_sliver_sets_the_time_step_and_runs_stable(device):
    """A 1:200 sliver bonded between two blocks squeezed together: the estimate is the sliver's,
    the run at that estimate is stable, and the blocks' own estimate is refused (and would blow up)."""
    model = _sliver_stack(device, A / 200)
    blocks_only = _sliver_stack(device, A / 200, with_sliver=False)
    assert model.body_names[model.dt_critical_body] == "sliver"
    assert model.dt_critical < 0.2 * blocks_only.dt_critical
    sim = Simulator(model, check_interval=100)
    state, control = model.state(), model.control()
    e0 = kinetic_energy(model, state)
    worst = 0.0
    for _ in range(10):
        sim.run(state, control, 1000)
        worst = max(worst, total_energy(model, state) / e0)
    assert worst < 1.05
    too_coarse = 0.5 * blocks_only.dt_critical
    with pytest.raises(ValueError, match=r"set by sliver"):
        Simulator(model, dt=too_coarse)
    sim.dt = too_coarse  # what ignoring the sliver would do
    with pytest.raises(InstabilityError, match=r"sliver \(body 1\)"):
        sim.run(model.state(), control, 5000)


# -- breakage cascade ------------------------------------------------------------------------------
def _colliding_discs(device, options=None, speed=50.0, strength=30e6):
    """Two bonded Voronoi discs (36 subgrains each, clipped pieces at the rim) hitting head-on
    at 2 x speed with bonds far too weak for it."""
    d = 60e-6
    s = brazilian_sample(disc_diameter=d, subgrain_size=10e-6, seed=1)
    b = ModelBuilder()
    for k, (dx, vx) in enumerate(((-0.55 * d, speed), (0.55 * d, -speed))):
        first = len(b.bodies)
        for i, p in enumerate(s.polygons):
            b.add_body(p + [dx, 0.15 * d * k], velocity=(vx, 0.0), grain=k, name=f"disc {k} subgrain {i}")
        b.add_bonds(s.bonds + first)
    law = ContactLaw(k_n=5.6e15, k_t=5.6e15, k_bond=5.6e15, t_bond=strength, c_bond=strength, gamma=0.1, mu_p=0.5,
                     gap_ini=4e-10)
    model = b.finalize(law, device=device, options=options or ContactOptions())
    return model, 0.3 * d / speed  # s: through each other and apart


def test_breakage_cascade_and_free_fragments_stay_finite_logged_and_conservative(device):
    model, duration = _colliding_discs(device)
    sim = Simulator(model, check_interval=100)
    steps = int(duration / sim.dt)
    state, control = model.state(), model.control()
    p0 = momentum(model, state)
    scale = float((model.body_mass_np * np.abs(state.body_qd.numpy()[:, 0])).sum())
    e0 = kinetic_energy(model, state)
    sim.run(state, control, steps)  # raises on any overflow or blow-up
    assert int(state.status.numpy()[0]) == 0  # no flag left behind unreported
    assert np.isfinite(state.body_q.numpy()).all() and np.isfinite(state.body_qd.numpy()).all()
    intact = state.bond_intact.numpy()[: model.n_bonds].astype(bool)
    events = state.breakage_events()
    assert len(events["bond"]) == int((~intact).sum())  # every break is in the log, once
    assert len(np.unique(events["bond"])) == len(events["bond"])
    assert (~intact).mean() > 0.5  # a cascade, not a few cracks
    a, b = model.bond_body_a_np[intact], model.bond_body_b_np[intact]
    links = coo_matrix((np.ones(len(a)), (a, b)), shape=(model.n_bodies, model.n_bodies))
    n_fragments, _ = connected_components(links, directed=False)
    assert n_fragments >= 20
    assert np.abs(momentum(model, state) - p0).max() < 1e-12 * scale
    assert total_energy(model, state) < e0


def test_overflow_during_a_cascade_is_reported(device):
    model, duration = _colliding_discs(device, options=ContactOptions(slots_per_node=1))
    sim = Simulator(model, check_interval=100)
    state, control = model.state(), model.control()
    with pytest.raises(BufferOverflowError, match=r"slots_per_node = 1; raise it to at least [2-9]"):
        sim.run(state, control, int(duration / sim.dt))


# -- periodic seam at speed ------------------------------------------------------------------------
def _seam_run(device, drift, steps=4000, n=5):
    """n x n hexagons imploding in y inside a periodic strip, all drifting at ``drift`` in x."""
    period = n * 2.2 * A
    b = random_packing(n, A, seed=4, jitter=0.1, speed=2.0, periodic_x=(0.0, period))
    yc = np.mean([s.vertices[:, 1].mean() for s in b.bodies])
    for s in b.bodies:
        cy = s.vertices[:, 1].mean()
        s.velocity = (s.velocity[0] + drift, s.velocity[1] - 5e5 * (cy - yc), s.velocity[2])
    b.set_domain(0.0, -2 * A, period, period + 2 * A)
    model, sim, state, control = make(b, device, gamma=0.0, mu_p=0.3)
    p0 = momentum(model, state)
    x_prev = state.body_q.numpy()[:, 0].copy()
    wraps = np.zeros(model.n_bodies, dtype=int)
    seam_pairs = set()
    node_body = np.repeat(model.node_body_np, model.slots)
    for _ in range(steps // 50):
        sim.run(state, control, 50)
        x = state.body_q.numpy()[:, 0].copy()
        wraps += (x - x_prev) < -0.5 * period
        x_prev = x
        part = state.contacts.slot_partner.numpy()
        on = np.flatnonzero(state.contacts.slot_lc.numpy() > 0)
        across = np.abs(x[node_body[on]] - x[part[on]]) > 0.5 * period
        seam_pairs |= set(zip(node_body[on][across].tolist(), part[on][across].tolist()))
    q, qd = state.body_q.numpy().copy(), state.body_qd.numpy().copy()
    return dict(q=q, qd=qd, t=steps * sim.dt, period=period, wraps=wraps, seam_pairs=seam_pairs,
                dp=np.abs(momentum(model, state) - p0).max() / np.abs(p0).max())


def test_periodic_seam_crossed_at_high_speed_by_many_bodies(device):
    """25 hexagons colliding while the whole packing drifts at 400 m/s (each crosses the seam
    about three times): the motion relative to the drift is the motion of the packing at rest."""
    rest = _seam_run(device, 0.0)
    fast = _seam_run(device, 400.0)
    assert fast["wraps"].min() >= 2
    assert len(fast["seam_pairs"]) >= 1  # contacts straddled the seam while it moved
    period = fast["period"]
    assert (fast["q"][:, 0] >= 0.0).all() and (fast["q"][:, 0] < period).all()
    d = fast["q"][:, :2] - rest["q"][:, :2]
    d[:, 0] -= 400.0 * fast["t"]
    d[:, 0] -= period * np.round(d[:, 0] / period)
    assert np.abs(d).max() < 1e-8 * A
    assert np.abs(fast["q"][:, 2] - rest["q"][:, 2]).max() < 1e-8
    assert np.allclose(fast["qd"][:, 0] - 400.0, rest["qd"][:, 0], atol=1e-6)
    assert fast["dp"] < 1e-12


# -- energy: what the engine does not conserve yet --------------------------------------------------
def _tilted_block(device, neighbour_gap_over_detection, pen=10e-9):
    """A block whose bottom-left corner is `pen` into a floor while its bottom-right corner hovers
    at the given fraction of the detection distance; returns (model, sim, state, control, th)."""
    probe = ModelBuilder()
    probe.add_wall(rect(0, -A / 2, 6 * A, A), name="floor")
    probe.add_body(rect(0, A / 2, A, A), name="block")
    detection = probe.finalize(ContactLaw(k_n=KN, k_t=KN, gamma=0.0, mu_p=0.0), device=device).detection
    th = math.asin((neighbour_gap_over_detection * detection + pen) / A)
    corner = np.array([[0, 0], [A, 0], [A, A], [0, A]])
    c, s = math.cos(th), math.sin(th)
    b = ModelBuilder()
    b.add_wall(rect(0, -A / 2, 6 * A, A), name="floor")
    b.add_body(corner @ np.array([[c, s], [-s, c]]) + [-A / 2, -pen], name="block")
    return (*make(b, device, gamma=0.0, mu_p=0.0), th, detection)


def test_loaded_corner_keeps_its_force_when_the_neighbour_node_leaves_detection(device):
    """A corner pressed into a floor while its neighbour node hovers within detection: the block
    is then tilted about that corner until the neighbour is out of range. The contact length of
    a loaded contact is kept, so the corner's force does not jump (it halved or doubled with the
    neighbour's state before the conservative law)."""
    model, sim, state, control, th, detection = _tilted_block(device, 0.99)
    sim.step(state, control)
    inside = float(state.body_f_last.numpy()[1, 1])
    # tilt about the pressed corner (-A/2, -10 nm) by the angle that lifts the neighbour by
    # 0.02 x detection, keeping the corner's depth
    dth = math.asin((1.01 * detection + 10e-9) / A) - th
    q = state.body_q.numpy().copy()
    pivot = np.array([-A / 2, -10e-9])
    c, s = math.cos(dth), math.sin(dth)
    r = q[1, :2] - pivot
    q[1, :2] = pivot + [c * r[0] - s * r[1], s * r[0] + c * r[1]]
    q[1, 2] += dth
    state.body_q.assign(q)
    state.body_qd.zero_()
    from gouge_warp.kernels.integrate import update_node_frames

    update_node_frames(model, state)
    sim.step(state, control)
    outside = float(state.body_f_last.numpy()[1, 1])
    assert inside > 0
    assert outside == pytest.approx(inside, rel=0.05)


def _vibrating_grain(device, gamma=0.0, mu=0.0, spin=0.0, noise=0.5, seed=0, drift=(3.0, -2.0)):
    """A bonded Voronoi disc (36 subgrains) in free flight with random subgrain velocities.

    Its grid covers the disc only: a long run must not let it drift away (bodies outside the
    grid pile into its border cells)."""
    rng = np.random.default_rng(seed)
    s = brazilian_sample(disc_diameter=60e-6, subgrain_size=10e-6, seed=1)
    centre = np.mean(np.concatenate(s.polygons), axis=0)
    b = ModelBuilder()
    for p in s.polygons:
        r = p.mean(axis=0) - centre
        v = np.array(drift) + spin * np.array([-r[1], r[0]]) + rng.normal(0, noise, 2)
        b.add_body(p, velocity=v, angular_velocity=spin)
    b.add_bonds(s.bonds)
    law = ContactLaw(k_n=KN, k_t=KN, k_bond=KN, t_bond=STRONG, c_bond=STRONG, gamma=gamma, mu_p=mu, gap_ini=4e-10)
    return b.finalize(law, device=device)


def staggered_energy(model, sim, state, control) -> float:
    """Total energy (J/m) for the symplectic Euler step: the kinetic energy of the velocities
    after a step (they live half a step after the positions) plus the mean of the elastic
    energies before and after the next step. It takes one more step. The plain sum of the kinetic
    energy and the last step's spring energy is half a step out of phase and swings by O(omega dt)
    where this swings by O((omega dt)^2)."""
    u0, k = elastic_energy(model, state), kinetic_energy(model, state)
    sim.step(state, control)
    return k + 0.5 * (u0 + elastic_energy(model, state))


def energy_record(model, sim, state, control, steps, samples):
    """E / E0 at `samples` times over `steps` steps, E0 the initial kinetic energy (no spring is
    loaded at the start)."""
    e0 = kinetic_energy(model, state)
    out = []
    for _ in range(samples):
        sim.run(state, control, steps // samples - 1)
        out.append(staggered_energy(model, sim, state, control) / e0)
    return np.array(out)


def energy_drift(record, window=8):
    """Relative change of the mean energy between the first and the last `window` samples: the
    gain or loss of the run, with the integrator's O((omega dt)^2) swing averaged out."""
    return float(record[-window:].mean() / record[:window].mean() - 1.0)


def test_undamped_bonded_grain_keeps_its_energy(device):
    """36 bonded subgrains vibrating, undamped and frictionless, 1e5 steps at the default
    dt_safety. Before the conservative law (3d20b56) the energy went x4 in 8000 steps (bonds
    jumping between the two edges of a triple junction); with the incremental tangential gap
    it still crept up by 3 % over 1e5 steps."""
    model = _vibrating_grain(device, drift=(0.0, 0.0))  # it must not leave its grid in 1e5 steps
    sim = Simulator(model, check_interval=1000)
    state, control = model.state(), model.control()
    record = energy_record(model, sim, state, control, 100_000, 40)
    print(f"\nundamped bonded grain on {device}: E/E0 {record.min():.4f}..{record.max():.4f}, "
          f"drift {energy_drift(record):+.2e}")
    assert state.bond_intact.numpy()[: model.n_bonds].all()
    assert abs(energy_drift(record)) < 5e-3
    assert record.max() < 1.1  # the swing of the integrator at dt_safety 0.7, not a growth


def test_frictionless_packing_keeps_its_energy_at_a_small_step(device):
    """Nine hexagons rattling in a box, undamped and frictionless, 1e5 steps at dt_safety 0.1.

    The law is conservative: what is left is the integrator's error at impacts (a stiffness that
    switches on mid-step), which shrinks with dt. Over the 10 seeds of 24 that start without
    overlap (benchmarks/energy_vs_dt.py, 7660fd1) the final energy is off by 3.3 % RMS (mean
    +1.7 %) at the default dt_safety 0.7, 1.6 % (mean 0.0 %) at 0.35, 0.38 % at 0.2; this
    seed at 0.1 within 0.05 % (docs/model.md)."""
    model = _frictionless_box(device)
    sim = Simulator(model, dt_safety=0.1, check_interval=1000)
    state, control = model.state(), model.control()
    record = energy_record(model, sim, state, control, 100_000, 40)
    print(f"\nfrictionless box on {device}: E/E0 {record.min():.5f}..{record.max():.5f}")
    assert np.abs(record - 1.0).max() < 5e-3


# -- run folders ------------------------------------------------------------------------------------
class TinyScene(Scene):
    """A page-long scene for the run-folder tests: nine hexagons in a box, a few records.

    fail_after: a blow-up (a NaN velocity) is injected before chunk number fail_after (0: the
    first chunk; -1: never). bad_geometry: one body is given a clockwise outline.
    """

    name = "tiny-test"
    scene_params = [
        Param("records", 6, "-", 1, 1000, "records to write", kind=int, low_open=False),
        Param("steps_per_record", 20, "steps", 1, None, "steps between records", kind=int, low_open=False),
        Param("fail_after", -1, "records", -1, None, "inject a blow-up before this chunk (-1: never)", kind=int,
              low_open=False),
        Param("bad_geometry", False, kind=bool, doc="give one body a clockwise outline"),
    ]
    common_overrides = dict(k_n=KN, k_t=KN, checkpoint_every_s=1e-9, snapshot_every=0, check_interval=10)
    observables = (Observable("time", "s", lambda s: s.state.time),
                   Observable("kinetic_energy", "J/m", lambda s: kinetic_energy(s.model, s.state)))
    phases = (Phase("rattle", "fixed walls", before_chunk=lambda s: s.count_chunk()),)

    def make_builder(self):
        return random_packing(3, A, seed=2, speed=1.0, box=True)

    def build(self, builder, sample) -> None:
        if self.config["bad_geometry"]:
            builder.add_body(rect(0, 10 * A, A, A)[::-1], name="inverted grain")

    def start(self) -> None:
        self.chunks = 0

    def record_travel(self):
        # a wall at 1 m/s travels steps_per_record steps' worth of metres per record
        return self.config["steps_per_record"] * self.sim.dt, 1.0

    def count_chunk(self) -> None:
        if self.chunks == self.config["fail_after"]:
            qd = self.state.body_qd.numpy().copy()
            qd[4, 0] = np.nan
            self.state.body_qd.assign(qd)
        self.chunks += 1

    def done(self) -> bool:
        return self.chunks >= self.config["records"]

    def summary(self, series) -> dict:
        return dict(records=len(series.rows))


def _tiny(device, **overrides):
    return TinyScene(TinyScene.configure(None, None, dict(device=device) | overrides))


def test_tiny_scene_runs_to_the_end(device, tmp_path):
    out = tmp_path / "run"
    summary = run_scene(_tiny(device), out, progress=False)
    assert summary["records"] == 6
    assert (out / "summary.json").exists() and (out / "run.log").exists()


def test_build_failure_leaves_no_run_folder(device, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="inverted grain: vertices are clockwise"):
        run_scene(_tiny(device, bad_geometry=True), out, progress=False)
    assert not out.exists()


def test_failure_in_the_first_chunk_leaves_no_run_folder(device, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(InstabilityError, match="non-finite"):
        run_scene(_tiny(device, fail_after=0), out, progress=False)
    assert not out.exists()


def test_failure_in_the_first_chunk_leaves_an_existing_folder_as_it_was(device, tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    with pytest.raises(InstabilityError):
        run_scene(_tiny(device, fail_after=0), out, progress=False)
    assert sorted(p.name for p in out.iterdir()) == []


def test_failure_mid_run_keeps_log_series_and_last_good_checkpoint(device, tmp_path):
    out = tmp_path / "run"
    with pytest.raises(InstabilityError, match=r"\(body 4\) showed a non-finite"):
        run_scene(_tiny(device, fail_after=3), out, progress=False)
    log = (out / "run.log").read_text()
    assert "run failed" in log and "InstabilityError" in log
    rows = (out / "series.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3  # the header and the three records before the blow-up
    assert not (out / "summary.json").exists()
    ckpt = latest_checkpoint(out)
    assert ckpt is not None
    saved = load_checkpoint(ckpt)
    assert 0 < saved["step"] <= 3 * 20
    assert np.isfinite(saved["state"]["body_q"]).all() and np.isfinite(saved["state"]["body_qd"]).all()
    from gouge_warp.scenarios.run_status import describe

    status = describe(out)  # `gouge-warp status` reads it back as failed, after its last good record
    assert status["state"] == "failed" and status["step"] >= saved["step"]


# -- the long run (slow: pytest -m slow) --------------------------------------------------------------
LONG = int(os.environ.get("GOUGE_WARP_LONG_STEPS", 1_000_000))  # a multiple of 10_000


def _angular_momentum(model, state):
    q, qd = state.body_q.numpy(), state.body_qd.numpy()
    dyn = model.body_kinematic_np == 0
    m, inertia = model.body_mass_np[dyn], model.body_inertia_np[dyn]
    return float((m * (q[dyn, 0] * qd[dyn, 1] - q[dyn, 1] * qd[dyn, 0])).sum() + (inertia * qd[dyn, 2]).sum())


@functools.lru_cache(maxsize=None)
def _spinning_grain_long_run(device):
    """1e6 steps of a bonded Voronoi grain spinning freely at 2e4 rad/s with the default damping;
    its internal vibration dies out within the first 10_000 steps. Sampled every 10_000 steps."""
    model = _vibrating_grain(device, gamma=0.3, mu=0.5, spin=2e4, noise=0.5, drift=(0.0, 0.0))
    sim = Simulator(model, check_interval=1000)
    state, control = model.state(), model.control()
    p0, l0 = momentum(model, state), _angular_momentum(model, state)
    scale = float((model.body_mass_np * np.hypot(*state.body_qd.numpy()[:, :2].T)).sum())
    energy, spin = [], []
    t0 = time.perf_counter()
    for _ in range(LONG // 10_000):
        sim.run(state, control, 10_000)
        energy.append(total_energy(model, state))
        spin.append(_angular_momentum(model, state) / l0)
    out = dict(wall=time.perf_counter() - t0, drift=float(np.abs(momentum(model, state) - p0).max() / scale),
               energy=np.array(energy) / energy[0], spin=np.array(spin), n_bodies=model.n_bodies,
               intact=bool(state.bond_intact.numpy()[: model.n_bonds].all()))
    print(f"\nlong run on {device}, {LONG} steps of {model.n_bodies} bonded subgrains in {out['wall']:.0f} s: "
          f"momentum drift {out['drift']:.2e} (relative); after the vibration died (step 10000): E/E_ref max "
          f"{out['energy'].max():.6f}, end {out['energy'][-1]:.6f}; angular momentum L/L0 end {spin[-1]:.6f}")
    return out


@pytest.mark.slow
def test_long_run_free_grain_keeps_its_momentum(device):
    run = _spinning_grain_long_run(device)
    assert run["drift"] < 1e-12
    assert run["intact"]


@pytest.mark.slow
def test_long_run_free_spinning_grain_gains_no_energy_and_keeps_its_spin(device):
    run = _spinning_grain_long_run(device)
    assert run["energy"].max() < 1.0 + 1e-4  # no growth once nothing moves inside the grain
    assert abs(run["spin"][-1] - 1.0) < 1e-6


def _frictionless_box(device):
    b = random_packing(3, A, seed=2, speed=2.0, box=True)
    return b.finalize(ContactLaw(k_n=KN, k_t=KN, gamma=0.0, mu_p=0.0), device=device)


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["frictionless box", "undamped bonded grain"])
def test_long_run_without_damping_does_not_gain_energy(device, scene):
    """The 1e5-step checks above over LONG steps: the bonded grain at the default dt_safety, the
    box at 0.1 (see test_frictionless_packing_keeps_its_energy_at_a_small_step for why)."""
    box = scene == "frictionless box"
    model = _frictionless_box(device) if box else _vibrating_grain(device, drift=(0.0, 0.0))
    sim = Simulator(model, dt_safety=0.1 if box else 0.7, check_interval=1000)
    state, control = model.state(), model.control()
    t0 = time.perf_counter()
    record = energy_record(model, sim, state, control, LONG, LONG // 10_000)
    print(f"\nlong run on {device}, {scene}: {state.step} steps in {time.perf_counter() - t0:.0f} s, "
          f"E/E0 {record.min():.5f}..{record.max():.5f}, drift {energy_drift(record):+.2e}")
    if box:
        # over 1e6 steps the impacts' integrator error adds up (measured: -0.8 %, a loss); what
        # this checks is that nothing gains energy
        assert record.max() < 1.005
    else:
        assert abs(energy_drift(record)) < 5e-3


def test_the_corner_wedge_prototype_takes_most_of_the_flank_landings_jump(device):
    """ContactOptions.corner_wedge (a prototype, off by default): the wedge measured against both
    sides of the partner's convex corner has no jump where the wall's root node crosses the
    square's bisector (tests/test_wedge_corner_design.py), so the landing over the flank, whose
    +0.35 % at dt_safety 0.0125 was that jump's work (docs/model.md), keeps its energy to well
    under half of that. The prototype does not remove every jump of this landing: at tilt 0 it
    leaves +0.15 %, not shrinking with dt (docs/model.md)."""
    from gouge_warp.model import ContactOptions

    errors = []
    for corner in (False, True):
        b = ModelBuilder()
        b.add_body(_into_tooth_root(-0.02 * A, -0.05), velocity=(0.0, -100.0), name="projectile")
        b.add_wall(_tooth_wall(), name="target")
        model, sim, state, control = make(b, device, dt_safety=0.0125, gamma=0.0, mu_p=0.0,
                                          options=ContactOptions(corner_wedge=corner))
        e0 = kinetic_energy(model, state)
        sim.run(state, control, int(1600 * 0.7 / 0.0125))
        assert not state.contacts.slot_fn.numpy().any()  # the bounce is over
        errors.append(abs(kinetic_energy(model, state) / e0 - 1.0))
    assert errors[1] < 0.5 * errors[0]
