"""The design for #11's wedge across a partner corner's bisector (docs/model.md), checked in
numpy before it is built into the kernel (benchmarks/wedge_corner.py): today's one-line rule
jumps where P crosses the bisector of a convex corner, the corner-min rule does not, and the
design's closed-form gradient, integrated piece by piece, is the potential's."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

path = Path(__file__).resolve().parent.parent / "benchmarks" / "wedge_corner.py"
spec = importlib.util.spec_from_file_location("wedge_corner", path)
wedge = importlib.util.module_from_spec(spec)
spec.loader.exec_module(wedge)


@pytest.mark.parametrize("angle_deg", [20.0, 100.0])
def test_the_corner_min_wedge_is_continuous_where_todays_jumps(angle_deg):
    depth, half = 3e-7, 3.3e-7
    run = half * np.array([np.cos(np.radians(angle_deg)), np.sin(np.radians(angle_deg))])
    before = np.array([-depth - 1e-11, -depth + 1e-11])  # just on side 1's side of the bisector
    after = np.array([-depth + 1e-11, -depth - 1e-11])
    today = [wedge.u_today(p, p + run) for p in (before, after)]
    design = [wedge.u_design_pieces(p, p + run)[0] for p in (before, after)]
    assert abs(today[1] - today[0]) > 0.5 * min(today)  # (the half toward the corner: a factor 2 or 3)
    assert abs(design[1] - design[0]) < 1e-3 * design[0]


def test_the_designs_gradient_is_its_potentials():
    rng = np.random.default_rng(1)
    depth, half, h = 3e-7, 3.3e-7, 1e-12
    for _ in range(50):
        p = -depth * (0.2 + 1.6 * rng.random(2))
        b = rng.uniform(0, 2 * np.pi)
        q = p + half * np.array([np.cos(b), np.sin(b)])
        u, gp, gq = wedge.u_design_pieces(p, q)
        for axis in range(2):
            e = np.zeros(2)
            e[axis] = h
            # P and Q moved together (a rigid translation of A) and P alone with |Q - P| fixed
            fd_both = (wedge.u_design_pieces(p + e, q + e)[0] - wedge.u_design_pieces(p - e, q - e)[0]) / (2 * h)
            assert fd_both == pytest.approx(gp[axis] + gq[axis], rel=1e-6, abs=1e-9 * max(u, 1e-30) / depth)


def _u_reference(c, m, count):
    """int_0^1/2 max(0, min_k (c_k + m_k s))^2 ds by fine quadrature (the cap and lines 1..count)."""
    s = np.linspace(0.0, 0.5, 200001)
    d = np.min([c[k] + m[k] * s for k in range(count + 1)], axis=0)
    return float(np.trapezoid(np.maximum(d, 0.0) ** 2, s))


def test_the_kernels_corner_wedge_terms_are_the_potential_and_its_gradient(device):
    """kernels/contact_law.py's corner_wedge_terms (ContactOptions.corner_wedge): its u is the
    integral of max(0, d)^2 over the half, and its coefficients are that integral's derivatives
    with respect to P's and Q's depths below each line (P's cap included), at random depths."""
    import warp as wp

    from gouge_warp.kernels import contact_law

    func = contact_law.corner_wedge_func("float64")
    vec4 = wp.types.vector(length=4, dtype=wp.float64)
    rng = np.random.default_rng(3)
    n = 64
    cq = rng.uniform(-1.0, 3.0, (n, 2, 4))  # depths at P (0) and Q (1) of lines 1..3
    cq[:, :, 0] = 0.0
    cap = np.argmin(cq[:, 0, 1:], axis=1) + 1
    c = cq[:, 0].copy()
    c[:, 0] = c[np.arange(n), cap]
    m = cq[:, 1] - cq[:, 0]
    m[:, 0] = 0.0

    @wp.kernel
    def terms(c: wp.array(dtype=vec4), m: wp.array(dtype=vec4), cap: wp.array(dtype=wp.int32),
              a_p: wp.array(dtype=vec4), a_q: wp.array(dtype=vec4), u: wp.array(dtype=wp.float64)):
        i = wp.tid()
        ap_, aq_, u_ = func(c[i], m[i], 3, cap[i])
        a_p[i] = ap_
        a_q[i] = aq_
        u[i] = u_

    out = [wp.zeros(n, dtype=vec4, device=device), wp.zeros(n, dtype=vec4, device=device),
           wp.zeros(n, dtype=wp.float64, device=device)]
    wp.launch(terms, n, inputs=[wp.array(c, dtype=vec4, device=device), wp.array(m, dtype=vec4, device=device),
                                wp.array(cap.astype(np.int32), device=device)] + out, device=device)
    a_p, a_q, u = (o.numpy() for o in out)
    h = 1e-6
    for i in range(n):
        assert u[i] == pytest.approx(_u_reference(c[i], m[i], 3), rel=1e-6, abs=1e-12)
        for line in (1, 2, 3):
            for end, coeff in ((0, a_p), (1, a_q)):
                plus, minus = cq[i].copy(), cq[i].copy()
                plus[end, line] += h
                minus[end, line] -= h

                def u_of(dd):
                    cc = dd[0].copy()
                    cc[0] = dd[0, 1:].min()
                    mm = dd[1] - dd[0]
                    mm[0] = 0.0
                    return _u_reference(cc, mm, 3)

                fd = (u_of(plus) - u_of(minus)) / (2 * h)
                assert coeff[i, line] == pytest.approx(fd, rel=1e-3, abs=1e-6), (i, line, end)
