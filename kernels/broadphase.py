"""Broadphase: a uniform grid of segments with a skin (Verlet-style) so it is rebuilt rarely.

Every active contour segment is inserted into each cell its bounding box, inflated by the
detection margin plus the skin, overlaps. A node then only reads its own cell: whatever segment
can come within the detection distance of it before the next rebuild is listed there. Long
segments (walls, teeth) are inserted cell by cell along their box, so a wall costs cells in
proportion to its length and never makes the search quadratic.

The grid is rebuilt when any body has moved (centroid shift plus radius times rotation) more
than half the skin since the last build. The decision is taken on the device (a flag per world,
and one "any world" flag that lets the clear and the binning return at once on the many steps
without a rebuild), so the step needs no host read and can be captured in a CUDA graph.

Cells store segment ids in fixed-capacity rows; a full row sets Status.CELL_OVERFLOW and the
count keeps growing so the host can report the capacity that was needed.

At each build every node also copies out of its cell the segments that can reach it before the
next build: those of other bodies within ``inflate`` of it (at the build's poses each point has
moved by at most half the skin when a rebuild is due, so a segment that is within the detection
reach of the node at some step was within ``inflate`` = reach + skin of it at the build), and
the segments of its intact bonds, whatever their distance. A cell lists every segment whose
inflated box covers it, about three times as many (16.6 against 5.6 per node on the quick
Brazilian disc, 5.8 against 3.5 on the hexagon packing), and the narrowphase reads the node's
list instead. The list keeps the cell's order, so the narrowphase meets the candidates it keeps
in the same order either way and the result is bit for bit that of reading the cell (CPU; on
CUDA a cell's order is that of the binning atomics either way). A node whose list would
overflow ``node_list_capacity`` gets none (count -1) and reads its cell until the next build.
"""


import functools

import warp as wp

from .data import structs_for, waits
from .types import KERNEL_OPTIONS, Status, StatusEntry, clamp_cell, types_for, wrap_cell


@functools.cache
def grid_struct(precision: str):
    """The Grid struct of one precision: the layout (model) and the cell lists (contacts)."""
    T = types_for(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.struct
    class GridLayout:
        """One world's grid layout (model constants): its cells are [cell_base, cell_base + nx ny)."""

        origin: vec2  # lower-left corner of cell (0, 0), m
        inv_cell: scalar  # 1 / cell size, 1/m
        nx: int  # columns (periodic models: the period's)
        ny: int  # rows
        cell_base: int  # the world's first cell in the shared cell arrays
        inflate: scalar  # detection reach of a segment's box: detection or overlap limit, plus skin, m
        half_skin: scalar  # a body that moved more than this since the last build triggers a rebuild, m
        period: scalar  # period along x, m (periodic models)

    @wp.struct
    class Grid:
        layout: wp.array(dtype=GridLayout)  # per world (one element for a single scene)
        n_cells: int  # cells of all worlds
        capacity: int  # segments a cell can list
        cell_world: wp.array(dtype=wp.int32)  # the world of each cell
        cell_count: wp.array(dtype=wp.int32)  # segments listed per cell (keeps counting past capacity)
        cell_items: wp.array(dtype=wp.int32)  # the segments of cell c: [c * capacity, c * capacity + count)
        build_q: wp.array(dtype=vec3)  # body poses at the last build
        rebuild_flag: wp.array(dtype=wp.int32)  # per world, 1: rebuild that world's cells in this step
        rebuild_any: wp.array(dtype=wp.int32)  # one element, 1: some world rebuilds in this step
        rebuild_count: wp.array(dtype=wp.int32)  # per world, its rebuilds (status[REBUILDS] counts steps with any)
        list_capacity: int  # segments a node's list can hold (0: no lists)
        list_count: wp.array(dtype=wp.int32)  # segments in each node's list, -1: none (read the cell)
        list_items: wp.array(dtype=wp.int32)  # node i's segments: [i * list_capacity, ... + list_count[i])

    return Grid, GridLayout


@functools.cache
def cell_function(precision: str, periodic: bool):
    """The wp.func giving the grid cell of a point (relative to its world's grid origin)."""
    _, GridLayout = grid_struct(precision)
    vec2 = types_for(precision).vec2

    @wp.func
    def cell_of(p: vec2, layout: GridLayout):
        ix = int(wp.floor(p[0] * layout.inv_cell))
        if wp.static(periodic):
            ix = wrap_cell(ix, layout.nx)
        else:
            ix = clamp_cell(ix, layout.nx)
        iy = clamp_cell(int(wp.floor(p[1] * layout.inv_cell)), layout.ny)
        return layout.cell_base + iy * layout.nx + ix

    return cell_of


@functools.cache
def build(precision: str, periodic: bool, batched: bool = False):
    T = types_for(precision)
    S = structs_for(precision)
    Grid, _ = grid_struct(precision)
    scalar, vec2 = T.scalar, T.vec2

    @wp.kernel(**KERNEL_OPTIONS)
    def grid_check(bodies: S.Bodies, body_q: wp.array(dtype=T.vec3), grid: Grid, info: S.StepInfo):
        """Raise the rebuild flag when a body has moved more than half the skin since the build."""
        b = wp.tid()
        w = bodies.world[b]
        if wp.static(batched):
            if waits(info, w):
                return  # (a waiting world does not move; its flag stays for its next step)
        layout = grid.layout[w]
        q = body_q[b]
        q0 = grid.build_q[b]
        dx = q[0] - q0[0]
        if wp.static(periodic):
            dx = dx - layout.period * wp.round(dx / layout.period)
        dy = q[1] - q0[1]
        disp = wp.sqrt(dx * dx + dy * dy) + bodies.radius[b] * wp.abs(q[2] - q0[2])
        if disp > layout.half_skin:
            grid.rebuild_flag[w] = 1
            grid.rebuild_any[0] = 1
        elif grid.rebuild_flag[w] != 0:  # raised by a fresh or restored state (or a body before)
            grid.rebuild_any[0] = 1

    @wp.kernel(**KERNEL_OPTIONS)
    def grid_clear(bodies: S.Bodies, n_bodies: int, body_q: wp.array(dtype=T.vec3), grid: Grid):
        """On a rebuild of a world: empty its cells and remember its poses of this build."""
        i = wp.tid()
        # most steps rebuild nothing: one shared flag, read once, instead of each cell's world
        # and that world's flag (which doubled the broadphase's cost on the CPU)
        if grid.rebuild_any[0] == 0:
            return
        if i < grid.n_cells:
            if grid.rebuild_flag[grid.cell_world[i]] != 0:
                grid.cell_count[i] = 0
        if i < n_bodies:
            if grid.rebuild_flag[bodies.world[i]] != 0:
                grid.build_q[i] = body_q[i]

    @wp.kernel(**KERNEL_OPTIONS)
    def grid_bin(contour: S.Contour, bodies: S.Bodies, body_q: wp.array(dtype=T.vec3), frames: S.NodeFrames,
                 grid: Grid, status: wp.array(dtype=wp.int32)):
        """On a rebuild of its world: list segment seg in every cell its inflated bounding box
        covers (the world's own cells: worlds never share one)."""
        seg = wp.tid()
        if grid.rebuild_any[0] == 0:
            return
        b = contour.node_body[seg]
        w = bodies.world[b]
        if grid.rebuild_flag[w] == 0:
            return
        if contour.seg_active[seg] == 0:
            return
        layout = grid.layout[w]
        q = body_q[b]
        centroid = vec2(q[0], q[1])
        p0 = centroid + frames.offset[seg]
        p1 = centroid + frames.offset[contour.node_next[seg]]
        inflate = layout.inflate
        lo = wp.min(p0, p1) - vec2(inflate, inflate) - layout.origin
        hi = wp.max(p0, p1) + vec2(inflate, inflate) - layout.origin
        inv_cell = layout.inv_cell
        nx = layout.nx
        ix0 = int(wp.floor(lo[0] * inv_cell))
        ix1 = int(wp.floor(hi[0] * inv_cell))
        iy0 = clamp_cell(int(wp.floor(lo[1] * inv_cell)), layout.ny)
        iy1 = clamp_cell(int(wp.floor(hi[1] * inv_cell)), layout.ny)
        if wp.static(periodic):
            # a box wider than the period wraps onto every column once
            if ix1 - ix0 >= nx:
                ix0 = 0
                ix1 = nx - 1
        else:
            ix0 = clamp_cell(ix0, nx)
            ix1 = clamp_cell(ix1, nx)
        capacity = grid.capacity
        for ix in range(ix0, ix1 + 1):
            cx = ix
            if wp.static(periodic):
                cx = wrap_cell(ix, nx)
            for iy in range(iy0, iy1 + 1):
                cell = layout.cell_base + iy * nx + cx
                k = wp.atomic_add(grid.cell_count, cell, 1)
                if k < capacity:
                    grid.cell_items[cell * capacity + k] = seg
                else:
                    wp.atomic_or(status, 0, int(Status.CELL_OVERFLOW))
                    wp.atomic_max(status, StatusEntry.NEEDED_CELL, k + 1)

    return grid_check, grid_clear, grid_bin


@functools.cache
def build_lists(precision: str, periodic: bool, slots: int, bonded: bool):
    """The kernel that makes each node's candidate list from its cell (see the module docstring).
    ``slots`` is compiled in, as in the narrowphase; ``bonded=False`` drops the bond lookup."""
    SLOTS = int(slots)
    T = types_for(precision)
    S = structs_for(precision)
    Grid, _ = grid_struct(precision)
    cell_of = cell_function(precision, periodic)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.func
    def turned(v: vec2, c: scalar, s: scalar):
        return vec2(c * v[0] - s * v[1], s * v[0] + c * v[1])

    @wp.func
    def bond_segment_of(slot_partner: wp.array(dtype=wp.int32), slot_bond: wp.array(dtype=wp.int32),
                        intact: wp.array(dtype=wp.int32), bond_segment: wp.array(dtype=wp.int32), base: int,
                        b: int, seg: int):
        """1 when seg is the segment of one of the node's intact bonds with b."""
        found = int(0)
        for m in range(wp.static(SLOTS)):
            if slot_partner[base + m] == b:
                pb = slot_bond[base + m]
                if pb >= 0:
                    if intact[pb] != 0 and bond_segment[pb] == seg:
                        found = 1
        return found

    @wp.kernel(**KERNEL_OPTIONS)
    def node_lists(contour: S.Contour, bodies: S.Bodies, body_q: wp.array(dtype=vec3), frames: S.NodeFrames,
                   grid: Grid, history: S.Slots, bonds: S.Bonds, force: int):
        """On a rebuild of its world (or always, with ``force``: a restored State): list node i's
        candidate segments, taken from its cell at the poses of the grid's build."""
        i = wp.tid()
        if force == 0:
            if grid.rebuild_any[0] == 0:
                return
        a = contour.node_body[i]
        w = bodies.world[a]
        if force == 0:
            if grid.rebuild_flag[w] == 0:
                return
        layout = grid.layout[w]
        # the node at the build's pose: at a build the frames are those of the build's poses; a
        # restored State's frames hold the present angle, turned back to the build's (a cosine
        # and sine per partner segment, which at every build would cost most of the rebuild)
        qa = grid.build_q[a]
        arm_a = frames.offset[i]
        if force != 0:
            da = qa[2] - body_q[a][2]
            arm_a = turned(arm_a, wp.cos(da), wp.sin(da))
        cell = cell_of(vec2(qa[0], qa[1]) + arm_a - layout.origin, layout)
        capacity = grid.capacity
        n_items = wp.min(grid.cell_count[cell], capacity)
        cap = grid.list_capacity
        base = i * cap
        kin_a = bodies.kinematic[a]
        node_body = contour.node_body
        node_next = contour.node_next
        offset = frames.offset
        # (the relative margin keeps round-off from dropping a segment the cell test would keep)
        reach = layout.inflate * scalar(1.0001)
        n = int(0)
        full = int(0)
        j = int(0)
        while j < n_items:
            seg = grid.cell_items[cell * capacity + j]
            j = j + 1
            b = node_body[seg]
            if b == a:
                continue
            if kin_a != 0 and bodies.kinematic[b] != 0:
                continue
            qb = grid.build_q[b]
            p0 = offset[seg]
            p1 = offset[node_next[seg]]
            if force != 0:
                db = qb[2] - body_q[b][2]
                cb = wp.cos(db)
                sb = wp.sin(db)
                p0 = turned(p0, cb, sb)
                p1 = turned(p1, cb, sb)
            edge = p1 - p0
            d0 = vec2(qb[0] - qa[0], qb[1] - qa[1]) + p0 - arm_a
            if wp.static(periodic):
                d0 = vec2(d0[0] - layout.period * wp.round(d0[0] / layout.period), d0[1])
            len2 = wp.dot(edge, edge)
            t = wp.clamp(-wp.dot(d0, edge) / len2, scalar(0.0), scalar(1.0))
            v = d0 + t * edge
            # (the narrowphase lets a projection overshoot a segment's end by 1e-6 of its length)
            lim = reach + scalar(2.0e-6) * wp.sqrt(len2)
            keep = int(0)
            if wp.dot(v, v) <= lim * lim:
                keep = 1
            if wp.static(bonded):
                if keep == 0:
                    keep = bond_segment_of(history.partner, history.bond, bonds.intact, bonds.segment,
                                           i * wp.static(SLOTS), b, seg)
            if keep != 0:
                if n < cap:
                    grid.list_items[base + n] = seg
                    n = n + 1
                else:
                    full = 1
        if full != 0:
            n = -1
        grid.list_count[i] = n

    return node_lists


def _list_launch(model, state, force: int, record: bool):
    kern = build_lists(model.precision, model.periodic, model.slots, model.bonded)
    inputs = [model.data.contour, model.data.bodies, state.body_q, state.frames_data(), state.contacts.grid_data(),
              state.contacts.slots_data(), state.bonds_data(), force]
    return wp.launch(kern, dim=model.n_nodes, inputs=inputs, device=model.device, record_cmd=record)


def launch(model, state, record: bool = False) -> list:
    """The broadphase of one step: check, and on a rebuild clear, bin and make the node lists
    (four launches; three without node lists). The launches after the check return at once
    unless Grid.rebuild_any is set (the CPU Simulator, which can read it for free, skips them).

    Returns the recorded launch commands when ``record`` (the Simulator replays them), else [].
    """
    check, clear, binning = build(model.precision, model.periodic, model.n_worlds > 1)
    grid = state.contacts.grid_data()
    d = model.data
    body_q = state.body_q
    args = [
        (check, model.n_bodies, [d.bodies, body_q, grid, state.info_data()]),
        (clear, max(model.n_cells, model.n_bodies), [d.bodies, model.n_bodies, body_q, grid]),
        (binning, model.n_nodes, [d.contour, d.bodies, body_q, state.frames_data(), grid, state.status]),
    ]
    cmds = [wp.launch(k, dim=n, inputs=i, device=model.device, record_cmd=record) for k, n, i in args]
    if model.node_list_capacity > 0:
        cmds.append(_list_launch(model, state, 0, record))
    return cmds if record else []


def remake_node_lists(model, state) -> None:
    """Make every node's list again from the present grid and the poses of its build: for a
    State whose grid was loaded (a checkpoint, a batch's joined members), whose lists are not
    stored. Changes nothing else, so the steps after it are those of the run that wrote the grid."""
    if model.node_list_capacity > 0:
        _list_launch(model, state, 1, False)
