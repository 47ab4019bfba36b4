"""2D analogues of the standard DEM verification cases, against their analytical solutions."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq
from scenes import RHO, make, rect

from gouge_warp.laws import ContactLaw
from gouge_warp.model import ContactOptions, ModelBuilder

A = 20e-6  # block side, m
K = 1e15  # contact stiffness, Pa/m


def spring_dashpot(mass_red, stiffness, damping):
    """Contact duration (s) and restitution of a linear spring-dashpot whose force is clamped at
    zero (a free contact never pulls): the bodies part when k x + c dx/dt reaches zero, with the
    overlap x not yet closed, and fly apart freely. The duration is from the overlap opening to
    its closing (gap crossing zero on the way out), as run_impact measures it."""
    w0 = math.sqrt(stiffness / mass_red)
    zeta = damping / (2 * math.sqrt(mass_red * stiffness))
    wd = w0 * math.sqrt(1 - zeta**2)
    if zeta == 0.0:
        return math.pi / wd, 1.0, zeta
    # overlap x(t) = (v0 / wd) exp(-zeta w0 t) sin(wd t) for v0 = 1; force / k = x + (2 zeta / w0) dx/dt
    def x(t):
        return math.exp(-zeta * w0 * t) * math.sin(wd * t) / wd

    def xdot(t):
        return math.exp(-zeta * w0 * t) * (math.cos(wd * t) - zeta * w0 * math.sin(wd * t) / wd)

    t_part = brentq(lambda t: x(t) + 2 * zeta / w0 * xdot(t), 0.5 * math.pi / wd, math.pi / wd)
    v_out = -xdot(t_part)
    return t_part + x(t_part) / v_out, v_out, zeta


def run_impact(model, sim, state, control, gap_fn, vel_fn, max_steps=20000):
    """Step until the bodies have touched and separated; return (duration, restitution)."""
    g_prev, t_prev = gap_fn(state), 0.0
    v0 = vel_fn(state)
    t_in = t_out = None
    for i in range(1, max_steps):
        sim.step(state, control)
        g, t = gap_fn(state), i * sim.dt
        if t_in is None and g_prev >= 0 > g:
            t_in = t_prev + (t - t_prev) * g_prev / (g_prev - g)
        if t_in is not None and g_prev < 0 <= g:
            t_out = t_prev + (t - t_prev) * (-g_prev) / (g - g_prev)
            break
        g_prev, t_prev = g, t
    assert t_in is not None and t_out is not None, "no complete contact"
    for _ in range(5):
        sim.step(state, control)
    return t_out - t_in, -vel_fn(state) / v0


@pytest.mark.parametrize("gamma", [0.0, 0.1, 0.3])
def test_normal_impact_two_blocks(device, gamma):
    v = 0.5
    b = ModelBuilder()
    b.add_body(rect(0, -A / 2 - 0.02 * A, A, A), velocity=(0, v))
    b.add_body(rect(0, A / 2 + 0.02 * A, A, A), velocity=(0, -v))
    model, sim, state, control = make(b, device, dt_safety=0.05, k_n=K, k_t=K, gamma=gamma, mu_p=0.0)
    m = model.body_mass_np[0]
    mred = m / 2
    # four node contacts (two per pass), each of contact length A/2
    lc = A / 2
    stiffness = 4 * K * lc
    damping = 4 * 2 * gamma * math.sqrt(mred * K * lc)
    t_c, e, _ = spring_dashpot(mred, stiffness, damping)

    def gap(s):
        q = s.body_q.numpy()
        return (q[1, 1] - q[0, 1]) - A

    def vrel(s):
        qd = s.body_qd.numpy()
        return qd[1, 1] - qd[0, 1]

    duration, restitution = run_impact(model, sim, state, control, gap, vrel)
    assert duration == pytest.approx(t_c, rel=0.02)
    assert restitution == pytest.approx(e, rel=0.02, abs=0.005)


@pytest.mark.parametrize("gamma", [0.0, 0.3])
@pytest.mark.parametrize("shift", [0.0, 1e-9, 1e-6])
def test_normal_impact_on_wall(device, gamma, shift):
    """A block lands flat on a wall whose nodes (spacing A) line up with its corners, or are
    shifted from them by shift * A (2e-14 m, 2e-11 m: far less than the overlap, ~3e-9 m). Only
    the block's two corners push. A wall node at a corner lies on the block's side, whose gap (0)
    is the smallest |gap| it has, and it carries no force: the limit of a node just inside the
    corner's line (on the side, at a gap of -shift * A) and of one just outside (no contact).
    Before 2026-12-22 the facing test dropped that side at exactly 90 degrees, so the aligned
    wall nodes pushed on the face (4 k_n L_c) and the same block shifted by 2e-14 m lasted 1.22x
    longer than aligned (docs/model.md, "Jumps at a partner's corner")."""
    v = 0.5
    b = ModelBuilder()
    b.add_body(rect(shift * A, A / 2 + 0.02 * A, A, A), velocity=(0, -v))
    b.add_wall(rect(0, -A / 2, 5 * A, A))
    opts = ContactOptions(wall_node_spacing=A)
    model, sim, state, control = make(b, device, dt_safety=0.05, options=opts, k_n=K, k_t=K, gamma=gamma, mu_p=0.0)
    m = model.body_mass_np[0]
    lc = A / 2  # each corner counts the half of the face whose other end also touches the wall
    t_c, e, _ = spring_dashpot(m, 2 * K * lc, 2 * 2 * gamma * math.sqrt(m * K * lc))

    def gap(s):
        return s.body_q.numpy()[0, 1] - A / 2

    def vel(s):
        return s.body_qd.numpy()[0, 1]

    duration, restitution = run_impact(model, sim, state, control, gap, vel)
    assert duration == pytest.approx(t_c, rel=0.02)
    assert restitution == pytest.approx(e, rel=0.02, abs=0.005)


def _oblique(device, mu, vt0, vn0=0.5, gamma=0.0):
    b = ModelBuilder()
    w, h = 10 * A, A  # a flat plate: friction at its face makes little torque
    b.add_body(rect(0, h / 2 + 0.01 * A, w, h), velocity=(vt0, -vn0))
    b.add_wall(rect(0, -A / 2, 200 * A, A))
    opts = ContactOptions(wall_node_spacing=A / 2)
    model, sim, state, control = make(b, device, dt_safety=0.05, options=opts, k_n=K, k_t=K, gamma=gamma, mu_p=mu)
    for _ in range(40000):
        sim.step(state, control)
        q = state.body_q.numpy()[0]
        if q[1] > h / 2 + 0.02 * A and state.body_qd.numpy()[0, 1] > 0:
            break
    qd = state.body_qd.numpy()[0]
    return qd, state.body_q.numpy()[0]


def test_oblique_impact_sliding(device):
    """Sliding throughout: the tangential impulse is mu times the normal impulse."""
    mu, vt0, vn0 = 0.3, 2.0, 0.5
    qd, q = _oblique(device, mu, vt0, vn0)
    dvn = qd[1] + vn0
    dvt = vt0 - qd[0]
    assert qd[1] > 0
    assert dvt == pytest.approx(mu * dvn, rel=0.01)
    assert abs(q[2]) < 1e-3  # the plate hardly rotates


def test_oblique_impact_sticking(device):
    """Sticking (high friction, k_t = k_n): the tangential spring reverses the tangential velocity."""
    mu, vt0, vn0 = 10.0, 0.05, 0.5
    qd, _ = _oblique(device, mu, vt0, vn0)
    assert qd[0] < 0
    assert qd[0] == pytest.approx(-vt0, rel=0.1)


@pytest.mark.parametrize("theta_deg,mu", [(20.0, 0.5), (35.0, 0.5), (30.0, 0.2)])
def test_block_on_incline(device, theta_deg, mu):
    """At rest when tan(theta) <= mu, else a = g (sin theta - mu cos theta) down the slope."""
    g = 1000.0  # a strong gravity keeps the run short; the law is linear in g
    th = math.radians(theta_deg)
    a = 1e-3
    t_hat = np.array([math.cos(th), math.sin(th)])  # up-slope direction
    n_hat = np.array([-math.sin(th), math.cos(th)])
    k = 1e12
    # settle overlap estimate: weight normal component over two passes of k * a
    overlap = RHO * a * a * g * math.cos(th) / (2 * k * a)
    b = ModelBuilder(gravity=(0.0, -g))
    c_block = n_hat * (a / 2 - overlap)
    b.add_body(rect(*c_block, a, a, th))
    c_wall = -n_hat * a / 2
    b.add_wall(rect(*c_wall, 40 * a, a, th))
    law = ContactLaw(k_n=k, k_t=k, mu_p=mu, gamma=0.3)
    model, sim, state, control = make(b, device, dt_safety=0.3, law=law,
                                      options=ContactOptions(wall_node_spacing=a / 2))
    settle = 400
    sim.run(state, control, settle)
    x0 = state.body_q.numpy()[0, :2] @ t_hat
    v0 = state.body_qd.numpy()[0, :2] @ t_hat
    n = 6000
    sim.run(state, control, n)
    T = n * sim.dt
    x1 = state.body_q.numpy()[0, :2] @ t_hat
    if math.tan(th) <= mu:
        assert abs(x1 - x0) < 1e-4 * 0.5 * g * T * T
    else:
        acc = 2 * (x1 - x0 - v0 * T) / T**2
        expected = -g * (math.sin(th) - mu * math.cos(th))
        assert acc == pytest.approx(expected, rel=0.02)


def test_column_at_rest_under_gravity(device):
    """A stack of blocks on a wall: each interface carries the weight above it. Between two
    blocks the four corners push (two per pass, L_c = a/2 each: stiffness 2 k a); on the wall
    only the bottom block's two corners do (k a): the wall's nodes under them sit on the block's
    sides at zero gap (docs/model.md, "a node exactly on B's corner")."""
    g, k, a = 1000.0, 1e12, 1e-3
    n = 3
    b = ModelBuilder(gravity=(0.0, -g))
    for i in range(n):
        b.add_body(rect(0, a / 2 + i * a, a, a))
    b.add_wall(rect(0, -a / 2, 5 * a, a))
    law = ContactLaw(k_n=k, k_t=k, mu_p=0.5, gamma=0.3)
    model, sim, state, control = make(b, device, dt_safety=0.3, law=law, options=ContactOptions(wall_node_spacing=a))
    sim.run(state, control, 6000)
    q = state.body_q.numpy()
    weight = model.body_mass_np[0] * g
    fn = state.contacts.slot_fn.numpy().reshape(model.n_nodes, model.slots)
    partner = state.contacts.slot_partner.numpy().reshape(model.n_nodes, model.slots)
    nb = model.node_body_np
    wall = n
    for i in range(n):
        below = wall if i == 0 else i - 1
        # both passes: nodes of body i on the body below, and nodes of the body below on i
        f = fn[(nb == i)[:, None] & (partner == below)].sum() + fn[(nb == below)[:, None] & (partner == i)].sum()
        assert f == pytest.approx(weight * (n - i), rel=1e-3)
        bottom_i = q[i, 1] - a / 2
        top_below = -0.0 if i == 0 else q[below, 1] + a / 2
        overlap = top_below - bottom_i
        stiffness = k * a if i == 0 else 2 * k * a
        assert overlap == pytest.approx(weight * (n - i) / stiffness, rel=1e-2)
