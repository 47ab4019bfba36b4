"""Small hand-built scenes shared by the engine tests."""

import numpy as np

from gouge_warp.laws import ContactLaw
from gouge_warp.model import ContactOptions, ModelBuilder
from gouge_warp.simulator import Simulator

RHO = 2700.0


def rect(cx, cy, w, h, angle=0.0):
    """CCW rectangle centred at (cx, cy), w x h (m), rotated by angle (rad)."""
    v = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    c, s = np.cos(angle), np.sin(angle)
    return v @ np.array([[c, s], [-s, c]]) + [cx, cy]


def ngon(cx, cy, r, n=6, phase=0.0):
    a = phase + 2 * np.pi * np.arange(n) / n
    return np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], 1)


def kinetic_energy(model, state):
    qd = state.body_qd.numpy()
    dyn = model.body_kinematic_np == 0
    m, inertia = model.body_mass_np[dyn], model.body_inertia_np[dyn]
    return float(0.5 * (m * (qd[dyn, 0] ** 2 + qd[dyn, 1] ** 2)).sum() + 0.5 * (inertia * qd[dyn, 2] ** 2).sum())


def elastic_energy(model, state):
    """Energy stored in the contact springs (J/m), from the last step's slot forces."""
    c = model.law.kernel_constants()
    lc = state.contacts.slot_lc.numpy()
    on = lc > 0
    fn, ft = state.contacts.slot_fn.numpy()[on], state.contacts.slot_ft.numpy()[on]
    lc = lc[on]
    return float((0.5 * fn**2 / (c["k_n"] * lc)).sum() + (0.5 * ft**2 / (c["k_t"] * lc)).sum())


def momentum(model, state):
    qd = state.body_qd.numpy()
    dyn = model.body_kinematic_np == 0
    return (model.body_mass_np[dyn, None] * qd[dyn, :2]).sum(axis=0)


def random_packing(n_side, r, seed=0, jitter=0.15, speed=0.5, box=None, periodic_x=None):
    """Hexagons on a jittered square lattice (not overlapping each other), random orientations
    and velocities. With ``box`` the walls sit at the lattice's edge, so a jittered hexagon may
    cut one for some seeds (14 of seeds 0 to 23 do; 2, which the energy tests use, does not)."""
    rng = np.random.default_rng(seed)
    b = ModelBuilder(periodic_x=periodic_x)
    pitch = 2.2 * r
    for i in range(n_side):
        for j in range(n_side):
            cx = (i + 0.5) * pitch + rng.uniform(-jitter, jitter) * r
            cy = (j + 0.5) * pitch + rng.uniform(-jitter, jitter) * r
            b.add_body(ngon(cx, cy, r, 6, rng.uniform(0, np.pi)), velocity=rng.normal(0, speed, 2),
                       angular_velocity=rng.normal(0, speed / r))
    if box:
        L = n_side * pitch
        t = r
        b.add_wall(rect(L / 2, -t / 2, L + 4 * t, t), name="bottom")
        b.add_wall(rect(L / 2, L + t / 2, L + 4 * t, t), name="top")
        b.add_wall(rect(-t / 2, L / 2, t, L), name="left")
        b.add_wall(rect(L + t / 2, L / 2, t, L), name="right")
    return b


def make(builder, device, dt_safety=0.2, law=None, options=None, precision="float64", **law_kw):
    law = law or ContactLaw(**({"k_n": 1e15, "k_t": 1e15} | law_kw))
    model = builder.finalize(law, device=device, precision=precision, options=options or ContactOptions())
    sim = Simulator(model, dt_safety=dt_safety)
    return model, sim, model.state(), model.control()
