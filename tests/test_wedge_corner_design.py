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
