"""The wedge of a half P-Q against a partner's convex corner: today's one-line rule against the
corner-min design of docs/model.md ("A design for the second way"), in numpy, no kernel.

    python benchmarks/wedge_corner.py [--depth 3e-7] [--half 3.3e-7] [--angle 20]

B is the quadrant x <= 0, y <= 0 (a 90 degree convex corner at the origin; side 1 is the top,
y = 0, outward normal +y; side 2 the right side, x = 0, outward normal +x). P moves along the
line x + y = -2 depth, across the corner's bisector x = y, and Q = P + half (cos a, sin a) is
the end of the half P-M that the wedge integrates (s in [0, 1], the half itself). Printed for
each P: the wedge's potential U = int max(0, d(s))^2 ds |Q - P| (k_n / 2 = 1) and the force on
P, by both rules.
- Today's (kernels/contact_law.py, wedge_forces): P's side is the one it is shallower below (the
  narrowphase's smallest |gap|). d(s) = d0 - s max(0, rise) against that side's line, cut where
  the half passes the corner (the convex end).
- The design: d(s) = min(D0, d_1(s), d_2(s)), D0 the shallower of P's two depths, d_i linear in s
  between P's and Q's depths below side i's line; no cut.
The script also checks the design's closed-form gradient, integrated piece by piece as a kernel
would, against central finite differences of U.
"""

from __future__ import annotations

import argparse

import numpy as np

N1, N2 = np.array([0.0, 1.0]), np.array([1.0, 0.0])


def depths(x: np.ndarray) -> tuple[float, float]:
    """Depths below side 1's and side 2's lines (positive inside B)."""
    return -float(x[1]), -float(x[0])


def u_today(p: np.ndarray, q: np.ndarray, n: int = 20001) -> float:
    """Today's rule, by quadrature: the side P is shallower below, its line only, cut at the corner."""
    d1, d2 = depths(p)
    side = 1 if d1 <= d2 else 2
    normal, d0 = (N1, d1) if side == 1 else (N2, d2)
    tangent_axis = 0 if side == 1 else 1  # along side 1 the corner is at x = 0; along side 2 at y = 0
    s = np.linspace(0.0, 1.0, n)
    x = p[None, :] + s[:, None] * (q - p)[None, :]
    rise = float((q - p) @ normal)
    d = d0 - s * max(0.0, rise)
    over = x[:, tangent_axis] <= 0.0  # still over B's side, not past its convex end
    f = np.where(over, np.maximum(d, 0.0) ** 2, 0.0)
    return float(np.trapezoid(f, s) * np.linalg.norm(q - p))


def u_design_pieces(p: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The design's U and its exact gradient (dU/dP, dU/dQ), piece by piece: d(s) is the min of
    three linear functions (the cap D0 and the two lines), so [0, 1] splits where the active one
    changes or d crosses 0, and each piece is a closed form."""
    dp, dq = np.array(depths(p)), np.array(depths(q))
    lines = [(dp[0], dq[0] - dp[0], N1), (dp[1], dq[1] - dp[1], N2)]  # d_i(s) = c + m s
    j = 0 if dp[0] <= dp[1] else 1
    funcs = [(dp[j], 0.0, None)] + lines  # the cap (constant), then the lines
    cuts = {0.0, 1.0}
    for a in range(3):
        c, m, _ = funcs[a]
        if m != 0.0 and 0.0 < -c / m < 1.0:
            cuts.add(-c / m)
        for b in range(a + 1, 3):
            c2, m2, _ = funcs[b]
            if m != m2 and 0.0 < (c2 - c) / (m - m2) < 1.0:
                cuts.add((c2 - c) / (m - m2))
    cuts = sorted(cuts)
    length = float(np.linalg.norm(q - p))
    u, gp, gq = 0.0, np.zeros(2), np.zeros(2)
    for s0, s1 in zip(cuts[:-1], cuts[1:]):
        mid = 0.5 * (s0 + s1)
        k = int(np.argmin([c + m * mid for c, m, _ in funcs]))
        c, m, normal = funcs[k]
        if c + m * mid <= 0.0:
            continue

        def moment(power):  # int_s0^s1 (c + m s) s^power ds
            return (c * (s1 ** (power + 1) - s0 ** (power + 1)) / (power + 1)
                    + m * (s1 ** (power + 2) - s0 ** (power + 2)) / (power + 2))

        i0 = (c * c * (s1 - s0) + c * m * (s1 ** 2 - s0 ** 2) + m * m * (s1 ** 3 - s0 ** 3) / 3.0)
        u += i0 * length
        # d depends on P and Q through the depths: d(depth)/dX = -normal. The cap is P's depth
        # below side j; line i is (1 - s) depth_i(P) + s depth_i(Q).
        if normal is None:
            gp += -2.0 * moment(0) * (N1 if j == 0 else N2) * length
        else:
            gp += -2.0 * (moment(0) - moment(1)) * normal * length
            gq += -2.0 * moment(1) * normal * length
    # |Q - P| is a rigid body's constant: it is held fixed in the gradient (as the kernel's len_q)
    return u, gp, gq


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--depth", type=float, default=3e-7, help="P's depth scale, m")
    ap.add_argument("--half", type=float, default=3.3e-7, help="the half's length |Q - P|, m")
    ap.add_argument("--angle", type=float, default=20.0, help="the half's direction, degrees from +x")
    args = ap.parse_args()
    a = np.radians(args.angle)
    run = args.half * np.array([np.cos(a), np.sin(a)])
    print(f"{'P offset from the bisector (m)':>32} {'U today':>12} {'U design':>12}")
    for t in np.array([-2e-8, -1e-9, -1e-11, 1e-11, 1e-9, 2e-8]):
        p = np.array([-args.depth + t, -args.depth - t])
        q = p + run
        print(f"{t:>32.1e} {u_today(p, q):>12.5e} {u_design_pieces(p, q)[0]:>12.5e}")
    # the design's closed-form gradient against central differences, at random poses near the corner
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(200):
        p = -args.depth * (0.2 + 1.6 * rng.random(2))
        q = p + args.half * np.array([np.cos(b := rng.uniform(0, 2 * np.pi)), np.sin(b)])
        u, gp, gq = u_design_pieces(p, q)
        h = 1e-12
        for g, which in ((gp, 0), (gq, 1)):
            for axis in range(2):
                e = np.zeros(2)
                e[axis] = h
                pp, qq = (p + e, q) if which == 0 else (p, q + e)
                pm, qm = (p - e, q) if which == 0 else (p, q - e)
                # |Q - P| held fixed, as the kernel holds it
                up = u_design_pieces(pp, qq)[0] / np.linalg.norm(qq - pp) * np.linalg.norm(q - p)
                um = u_design_pieces(pm, qm)[0] / np.linalg.norm(qm - pm) * np.linalg.norm(q - p)
                fd = (up - um) / (2 * h)
                scale = max(abs(fd), abs(g[axis]), 1e-30 + abs(u) / args.depth)
                worst = max(worst, abs(fd - g[axis]) / scale)
    print(f"design gradient against central differences, 200 random poses: worst relative error {worst:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
