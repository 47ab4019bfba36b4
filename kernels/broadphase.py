"""Broadphase: a uniform grid of segments with a skin (Verlet-style) so it is rebuilt rarely.

Every active contour segment is inserted into each cell its bounding box, inflated by the
detection margin plus the skin, overlaps. A node then only reads its own cell: whatever segment
can come within the detection distance of it before the next rebuild is listed there. Long
segments (walls, teeth) are inserted cell by cell along their box, so a wall costs cells in
proportion to its length and never makes the search quadratic.

The grid is rebuilt when any body has moved (centroid shift plus radius times rotation) more
than half the skin since the last build. The decision is taken on the device (a flag), so the
step needs no host read and can be captured in a CUDA graph.

Cells store segment ids in fixed-capacity rows; a full row sets STATUS_CELL_OVERFLOW and the
count keeps growing so the host can report the capacity that was needed.
"""


import functools

import warp as wp

from .types import STATUS_CELL_OVERFLOW, STATUS_NEEDED_CELL, STATUS_REBUILDS, clamp_cell, types_for, wrap_cell


@functools.cache
def build(precision: str, periodic: bool):
    T = types_for(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.kernel(module="unique")
    def grid_check(
        # Model:
        body_radius: wp.array(dtype=scalar),
        half_skin: scalar,
        period: scalar,
        # State in:
        body_q: wp.array(dtype=vec3),
        build_q: wp.array(dtype=vec3),
        # State out:
        rebuild_flag: wp.array(dtype=wp.int32),
    ):
        b = wp.tid()
        q = body_q[b]
        q0 = build_q[b]
        dx = q[0] - q0[0]
        if wp.static(periodic):
            dx = dx - period * wp.round(dx / period)
        dy = q[1] - q0[1]
        disp = wp.sqrt(dx * dx + dy * dy) + body_radius[b] * wp.abs(q[2] - q0[2])
        if disp > half_skin:
            rebuild_flag[0] = 1

    @wp.kernel(module="unique")
    def grid_clear(
        # Model:
        n_cells: int,
        n_bodies: int,
        # State in:
        body_q: wp.array(dtype=vec3),
        rebuild_flag: wp.array(dtype=wp.int32),
        # State out:
        cell_count: wp.array(dtype=wp.int32),
        build_q: wp.array(dtype=vec3),
        status: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        if rebuild_flag[0] == 0:
            return
        if i < n_cells:
            cell_count[i] = 0
        if i < n_bodies:
            build_q[i] = body_q[i]
        if i == 0:
            status[STATUS_REBUILDS] = status[STATUS_REBUILDS] + 1

    @wp.kernel(module="unique")
    def grid_bin(
        # Model:
        node_body: wp.array(dtype=wp.int32),
        node_next: wp.array(dtype=wp.int32),
        seg_active: wp.array(dtype=wp.int32),
        grid_origin: vec2,
        inv_cell: scalar,
        nx: int,
        ny: int,
        cell_capacity: int,
        inflate: scalar,
        # State in:
        body_q: wp.array(dtype=vec3),
        node_offset: wp.array(dtype=vec2),
        rebuild_flag: wp.array(dtype=wp.int32),
        # State out:
        cell_count: wp.array(dtype=wp.int32),
        cell_items: wp.array(dtype=wp.int32),
        status: wp.array(dtype=wp.int32),
    ):
        s = wp.tid()
        if rebuild_flag[0] == 0:
            return
        if seg_active[s] == 0:
            return
        b = node_body[s]
        q = body_q[b]
        c = vec2(q[0], q[1])
        p0 = c + node_offset[s]
        p1 = c + node_offset[node_next[s]]
        lo = wp.min(p0, p1) - vec2(inflate, inflate) - grid_origin
        hi = wp.max(p0, p1) + vec2(inflate, inflate) - grid_origin
        ix0 = int(wp.floor(lo[0] * inv_cell))
        ix1 = int(wp.floor(hi[0] * inv_cell))
        iy0 = clamp_cell(int(wp.floor(lo[1] * inv_cell)), ny)
        iy1 = clamp_cell(int(wp.floor(hi[1] * inv_cell)), ny)
        if wp.static(periodic):
            # a box wider than the period wraps onto every column once
            if ix1 - ix0 >= nx:
                ix0 = 0
                ix1 = nx - 1
        else:
            ix0 = clamp_cell(ix0, nx)
            ix1 = clamp_cell(ix1, nx)
        for ix in range(ix0, ix1 + 1):
            cx = ix
            if wp.static(periodic):
                cx = wrap_cell(ix, nx)
            for iy in range(iy0, iy1 + 1):
                cell = iy * nx + cx
                k = wp.atomic_add(cell_count, cell, 1)
                if k < cell_capacity:
                    cell_items[cell * cell_capacity + k] = s
                else:
                    wp.atomic_or(status, 0, STATUS_CELL_OVERFLOW)
                    wp.atomic_max(status, STATUS_NEEDED_CELL, k + 1)

    return grid_check, grid_clear, grid_bin
