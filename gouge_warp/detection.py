"""Contact detection outside the step: the initial candidates a Model's finalize needs (bonds,
the grid's cell capacity) and the overlap check of a starting packing."""

from __future__ import annotations

import numpy as np

from .kernels import broadphase, narrowphase
from .kernels.types import Status, StatusEntry
from .state import State


def detect_contacts(model) -> dict[str, np.ndarray]:
    """Run the broadphase and narrowphase once on the initial poses; return the candidates.

    Also fixes ``model.cell_capacity`` when the options leave it open: eight times the largest
    initial need (compaction and fragments crowd cells during a run: a crushed zone under a
    Brazilian platen needed 126 where 30 were needed at the start), at least 128.
    """
    if not hasattr(model, "cell_capacity"):
        model.cell_capacity = model.options.cell_capacity or 256
    while True:
        state = State(model)
        broadphase.launch(model, state)
        narrowphase.launch(model, state)
        status = state.status.numpy()
        if status[StatusEntry.FLAGS] & Status.CELL_OVERFLOW and model.options.cell_capacity is None:
            model.cell_capacity = int(status[StatusEntry.NEEDED_CELL]) * 2
            continue
        break
    counts = state.contacts.cell_count.numpy()
    if model.options.cell_capacity is None:
        model.cell_capacity = int(max(128, 8 * counts.max()))
    c = state.contacts
    return dict(partner=c.candidate_partner.numpy(), gap=c.candidate_gap.numpy(), segment=c.candidate_segment.numpy(),
                xi=c.candidate_xi.numpy(), status=status, max_cell_count=int(counts.max()))


def check_initial_overlaps(model, tolerance: float | None = None) -> list[tuple[str, str, float]]:
    """Pairs of bodies whose polygons overlap at the start, by exact polygon intersection (shapely).

    tolerance: overlaps thinner than this (m; default 1 % of the median subgrain size) are
    ignored; bonded pairs are exempt (they share edges). Periodic images are checked too.
    Returns (body name, partner name, overlap depth estimate in m = -area / shared length),
    deepest first. Walls do not overlap each other by construction and are not compared.
    """
    import shapely
    import shapely.affinity

    tol = tolerance if tolerance is not None else 0.01 * model.median_size
    polys = [shapely.Polygon(v) for v in model.body_vertices_world(model.q0_np)]
    tree = shapely.STRtree(polys)
    shifts = [0.0] + ([-model.period, model.period] if model.periodic else [])
    bonded = {tuple(p) for p in model.bond_pairs_np.tolist()}
    kin = model.body_kinematic_np
    found: dict[tuple[int, int], float] = {}
    for shift in shifts:
        moved = [shapely.affinity.translate(p, shift) for p in polys] if shift else polys
        left, right = tree.query(moved, predicate="intersects")
        for i, j in zip(left.tolist(), right.tolist()):
            if i == j or (kin[i] and kin[j]) or (min(i, j), max(i, j)) in bonded:
                continue
            inter = moved[i].intersection(polys[j])
            if inter.area <= 0:
                continue
            depth = inter.area / max(inter.length / 2, 1e-300)  # area over half its perimeter
            if depth > tol:
                key = (min(i, j), max(i, j))
                found[key] = max(found.get(key, 0.0), depth)
    return [(model.body_names[i], model.body_names[k], -d) for (i, k), d in sorted(found.items(), key=lambda x: -x[1])]
