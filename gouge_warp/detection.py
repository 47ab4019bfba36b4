"""Contact detection outside the step: the initial candidates a Model's finalize needs (bonds,
the grid's cell capacity) and the overlap check of a starting packing."""

from __future__ import annotations

import numpy as np

from .kernels import broadphase, narrowphase
from .kernels.types import Status, StatusEntry
from .state import State


def max_cell_capacity(n_cells: int) -> int:
    """The largest cell capacity whose grid items (n_cells x capacity, one int32-indexed array
    and int32 index arithmetic in the kernels) stay below 2^31."""
    return (2**31 - 1) // max(int(n_cells), 1)


def detect_contacts(model) -> dict[str, np.ndarray]:
    """Run the broadphase and narrowphase once on the initial poses; return the candidates.

    Also fixes ``model.cell_capacity`` when the options leave it open: eight times the largest
    initial need (compaction and fragments crowd cells during a run: a crushed zone under a
    Brazilian platen needed 126 where 30 were needed at the start), at least 128, at most what
    keeps the grid's items below 2^31 (:func:`max_cell_capacity`).
    """
    # The grid's items (cells x capacity) are one int32-indexed array: a million-subgrain
    # packing has 1e7 cells, where 256 per cell would not fit. Above that limit the default
    # capacity keeps less than its margin (a cell that overflows later stops the run, naming
    # the option); a capacity that cannot hold even the initial need is an error.
    limit = max_cell_capacity(model.n_cells)
    given = model.options.cell_capacity
    if given is not None and given > limit:
        raise ValueError(f"ContactOptions.cell_capacity = {given}: {model.n_cells} grid cells of {given} segments "
                         f"are more than 2^31 - 1 items; at most {limit} here (or a tighter domain: set_domain)")
    if not hasattr(model, "cell_capacity"):
        model.cell_capacity = given or min(256, limit)
    while True:
        state = State(model)
        broadphase.launch(model, state)
        narrowphase.launch(model, state)
        status = state.status.numpy()
        if status[StatusEntry.FLAGS] & Status.CELL_OVERFLOW and given is None:
            need = int(status[StatusEntry.NEEDED_CELL])
            if need > limit:
                raise ValueError(f"a grid cell needs {need} segments at the start, and {model.n_cells} cells of "
                                 f"{need} are more than 2^31 - 1 items (at most {limit} per cell): set a tighter "
                                 "domain (ModelBuilder.set_domain)")
            model.cell_capacity = min(need * 2, limit)
            continue
        break
    counts = state.contacts.cell_count.numpy()
    if given is None:
        model.cell_capacity = int(min(max(128, 8 * counts.max()), limit))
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
