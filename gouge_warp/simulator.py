"""Simulator: the step (broadphase -> narrowphase -> contact law -> integrate), the time-step
estimate, and the status word turned into Python exceptions.

A step is a fixed sequence of kernel launches with no host read, no allocation and no Python
branch on device values, so it is captured once in a CUDA graph and replayed. On the CPU the
launches are pre-recorded (``record_cmd``), which cuts Python's per-launch cost about sixfold.
The host reads the status word every ``check_interval`` steps.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .errors import BufferOverflowError, InstabilityError
from .kernels import broadphase, contact_law, integrate, narrowphase
from .kernels.types import (
    STATUS_BAD_BODY,
    STATUS_BAD_STEP,
    STATUS_CELL_OVERFLOW,
    STATUS_DEEP_PENETRATION,
    STATUS_EVENT_OVERFLOW,
    STATUS_NEEDED_CELL,
    STATUS_NEEDED_SLOTS,
    STATUS_NONFINITE,
    STATUS_RUNAWAY,
    STATUS_SLOT_OVERFLOW,
)

TIE_EPS = 1e-6  # relative facing tie-break in the narrowphase (m per m of segment length)
GRAPH_STEPS = 16  # steps per captured CUDA graph


def update_node_frames(model, state) -> None:
    _, frames = integrate.build(model.precision, model.periodic)
    # a pose update only: dt = 0 and a scratch clock, so the state's step counter is untouched
    scratch = wp.zeros(1, dtype=wp.int32, device=model.device)
    wp.launch(frames, dim=model.n_nodes, device=model.device,
              inputs=[model.node_body, model.node_local, model.node_normal_local, state.body_q, model.types.scalar(0.0)],
              outputs=[state.node_offset, state.node_normal, scratch,
                       wp.zeros(1, dtype=model.types.scalar, device=model.device)])


def _grid_launches(model, state):
    check, clear, binning = broadphase.build(model.precision, model.periodic)
    T = model.types
    s = T.scalar
    return [
        (check, model.n_bodies, [model.body_radius, s(0.5 * model.skin), s(model.period),
                                 state.body_q, state.build_q, state.rebuild_flag]),
        (clear, max(model.n_cells, model.n_bodies), [model.n_cells, model.n_bodies, state.body_q, state.rebuild_flag,
                                                     state.cell_count, state.build_q, state.status]),
        (binning, model.n_nodes, [model.node_body, model.node_next, model.seg_active, T.vec2(*model.grid_origin),
                                  s(1.0 / model.cell_size), model.nx, model.ny, model.cell_capacity, s(model.inflate),
                                  state.body_q, state.node_offset, state.rebuild_flag,
                                  state.cell_count, state.cell_items, state.status]),
    ]


def _narrow_launch(model, state):
    T = model.types
    s = T.scalar
    kern = narrowphase.build(model.precision, model.periodic)
    new_limit = model.new_contact_limit
    return (kern, model.n_nodes, [
        model.node_body, model.node_next, model.body_kinematic, model.bond_segment, T.vec2(*model.grid_origin),
        s(1.0 / model.cell_size),
        model.nx, model.ny, model.cell_capacity, model.slots, s(model.detection), s(model.penetration_limit),
        s(new_limit),
        s(TIE_EPS), s(model.period),
        state.body_q, state.node_offset, state.node_normal, state.cell_count, state.cell_items,
        state.slot_partner, state.slot_tangential, state.slot_bond, state.slot_gap, state.slot_lc, state.step_index,
        state.c_partner, state.c_segment, state.c_gap, state.c_normal, state.c_arm_b, state.c_xi, state.c_tangential,
        state.c_lc, state.c_bond, state.c_score, state.bond_intact, state.event_count, state.event_bond, state.event_step,
        state.event_mode, state.rebuild_flag, state.status,
    ])


def detect_contacts(model) -> dict[str, np.ndarray]:
    """Run the broadphase and narrowphase once on the initial poses; return the candidates.

    Used at finalize (to create bonds and size the grid cells) and by the overlap check.
    """
    from .state import State

    if not hasattr(model, "cell_capacity"):
        model.cell_capacity = model.options.cell_capacity or 256
    while True:
        state = State(model)
        for kern, dim, inputs in _grid_launches(model, state) + [_narrow_launch(model, state)]:
            wp.launch(kern, dim=dim, inputs=inputs, device=model.device)
        status = state.status.numpy()
        if status[0] & STATUS_CELL_OVERFLOW and model.options.cell_capacity is None:
            model.cell_capacity = int(status[STATUS_NEEDED_CELL]) * 2
            continue
        break
    counts = state.cell_count.numpy()
    if model.options.cell_capacity is None:
        # Compaction and fragments crowd cells during a run (a crushed zone under a Brazilian
        # platen needed 126 where 30 were needed at the start): eight times the initial need.
        model.cell_capacity = int(max(128, 8 * counts.max()))
    return dict(partner=state.c_partner.numpy(), gap=state.c_gap.numpy(), segment=state.c_segment.numpy(),
                xi=state.c_xi.numpy(),
                status=status, max_cell_count=int(counts.max()))


class Simulator:
    """Steps a Model's State under a Control.

    dt: time step in s; None means ``dt_safety * model.dt_critical``.
    dt_safety: fraction of the critical step estimate, in (0, 1]; larger values are refused.
    check_interval: steps between host reads of the status word (overflows, blow-ups).
    use_graph: capture the step in a CUDA graph on CUDA devices (ignored on the CPU).
    """

    def __init__(self, model, dt: float | None = None, dt_safety: float = 0.7, check_interval: int = 200,
                 use_graph: bool = True):
        if not (isinstance(dt_safety, (int, float)) and math.isfinite(dt_safety) and 0 < dt_safety <= 1.0):
            raise ValueError(f"dt_safety must be in (0, 1] (fraction of the critical time step), got {dt_safety!r}")
        if not (isinstance(check_interval, (int, np.integer)) and check_interval >= 1):
            raise ValueError(f"check_interval must be an integer >= 1, got {check_interval!r}")
        self.model = model
        self.dt_safety = float(dt_safety)
        if dt is None:
            dt = self.dt_safety * model.dt_critical
        self.dt = self.validate_dt(dt)
        self.check_interval = int(check_interval)
        self.use_graph = use_graph and model.device.startswith("cuda")
        self._cache: dict = {}

    def validate_dt(self, dt: float) -> float:
        m = self.model
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive time step in s, got {dt!r}")
        if dt > m.dt_critical:
            raise ValueError(
                f"dt = {dt:.3e} s exceeds the critical time step estimate {m.dt_critical:.3e} s "
                f"(set by {m.body_names[m.dt_critical_body]}: mass and contact stiffness); "
                f"use dt <= {m.dt_critical:.3e} s or dt_safety <= 1")
        return float(dt)

    # -- the step ---------------------------------------------------------------------------
    def _launch_list(self, state, control, dt: float):
        m = self.model
        T = m.types
        s = T.scalar
        law = contact_law.build(m.precision, m.bonded)
        integ, frames = integrate.build(m.precision, m.periodic)
        c = m.law.kernel_constants()
        launches = _grid_launches(m, state) + [_narrow_launch(m, state)]
        launches.append((law, m.n_nodes, [
            m.node_body, m.node_prev, m.node_next, m.seg_length, m.body_inv_mass, m.bond_gap0, m.bond_lc, m.bond_xi0,
            m.slots,
            s(c["k_n"]), s(c["k_t"]), s(c["mu"]), s(c["gamma"]), s(c["k_bond"]), s(c["t_pass"]), s(c["c_pass"]),
            s(m.overlap_limit), s(dt),
            state.body_qd, state.node_offset, state.c_partner, state.c_gap, state.c_normal, state.c_arm_b, state.c_xi,
            state.c_tangential, state.c_lc, state.c_bond, state.step_index,
            state.slot_partner, state.slot_tangential, state.slot_bond, state.slot_fn, state.slot_ft, state.slot_lc,
            state.slot_gap, state.body_f, state.bond_intact, state.event_count, state.event_bond, state.event_step, state.event_mode,
            state.status, state.min_gap,
        ]))
        launches.append((integ, m.n_bodies, [
            m.body_inv_mass, m.body_inv_inertia, m.body_kinematic, T.vec2(*m.gravity), s(m.period_x0), s(m.period),
            s(m.runaway_step), s(dt),
            control.wall_velocity, control.wall_mode, control.wall_force, control.wall_mass, control.wall_damping,
            control.wall_follow_time,
            state.body_q, state.body_qd, state.body_f, state.body_f_last, state.body_f_sum, state.wall_v_ref,
            state.step_index,
            state.sim_time,
            state.status,
        ]))
        launches.append((frames, m.n_nodes, [m.node_body, m.node_local, m.node_normal_local, state.body_q, s(dt),
                                             state.node_offset, state.node_normal, state.step_index,
                                             state.sim_time]))
        return launches

    def _runner(self, state, control, dt: float):
        key = (id(state), id(control), dt)
        runner = self._cache.get(key)
        if runner is None:
            launches = self._launch_list(state, control, dt)
            dev = self.model.device
            if self.use_graph:
                for kern, _, _ in launches:  # compile before capturing: no module load inside a graph
                    wp.load_module(kern.module, device=dev)
                wp.synchronize_device(dev)
                graphs = {}
                for k in (GRAPH_STEPS, 1):  # one graph of GRAPH_STEPS steps amortises the replay call
                    with wp.ScopedCapture(device=dev, force_module_load=False) as cap:
                        for _ in range(k):
                            for kern, dim, inputs in launches:
                                wp.launch(kern, dim=dim, inputs=inputs, device=dev)
                    graphs[k] = cap.graph

                def runner(n, graphs=graphs):
                    for _ in range(n // GRAPH_STEPS):
                        wp.capture_launch(graphs[GRAPH_STEPS])
                    for _ in range(n % GRAPH_STEPS):
                        wp.capture_launch(graphs[1])
            else:
                cmds = [wp.launch(k, dim=d, inputs=i, device=dev, record_cmd=True) for k, d, i in launches]

                def runner(n, cmds=cmds):
                    for _ in range(n):
                        for cmd in cmds:
                            cmd.launch()
            # keep references so that id() keys stay valid while cached
            self._cache[key] = runner = (runner, state, control)
        return runner[0]

    def step(self, state, control, dt: float | None = None) -> None:
        """Advance one step (no status check; see run)."""
        self._runner(state, control, self.dt if dt is None else self.validate_dt(dt))(1)

    def run(self, state, control, n_steps: int, dt: float | None = None) -> None:
        """Advance n_steps, checking the status word every check_interval steps.

        Raises BufferOverflowError or InstabilityError within one check interval of the event.
        """
        dt = self.dt if dt is None else self.validate_dt(dt)
        runner = self._runner(state, control, dt)
        done = 0
        while done < n_steps:
            k = min(self.check_interval, n_steps - done)
            runner(k)
            done += k
            self.check(state)

    def check(self, state) -> None:
        """Read the status word and raise the matching exception, if any."""
        st = state.status.numpy()
        flags = int(st[0])
        if not flags:
            return
        m = self.model
        if flags & STATUS_NONFINITE or flags & STATUS_RUNAWAY:
            b = int(st[STATUS_BAD_BODY])
            what = "a non-finite pose or velocity" if flags & STATUS_NONFINITE else (
                f"a displacement above {m.runaway_step:.3g} m in one step")
            raise InstabilityError(
                f"{m.body_names[b]} (body {b}) showed {what} at step {int(st[STATUS_BAD_STEP])}: the integration "
                f"blew up. Likely causes: dt = {self.dt:.3e} s too large for the stiffest contact (critical estimate "
                f"{m.dt_critical:.3e} s), a deep initial overlap, or an imposed wall velocity that is too fast")
        if flags & STATUS_DEEP_PENETRATION:
            b = int(st[STATUS_BAD_BODY])
            raise InstabilityError(
                f"{m.body_names[b]} (body {b}): a contact overlap exceeded the limit "
                f"({m.overlap_limit:.3g} m, ContactOptions.overlap_fraction = {m.options.overlap_fraction:g} of the median subgrain size) at step {int(st[STATUS_BAD_STEP])}: "
                f"the next steps could tunnel through. "
                f"Likely causes: a loading velocity too fast for the contact stiffness, dt = {self.dt:.3e} s too "
                f"large, or an initial overlap")
        if flags & STATUS_SLOT_OVERFLOW:
            raise BufferOverflowError(
                f"contact slots per node overflowed: a node touched {int(st[STATUS_NEEDED_SLOTS])} partner bodies, "
                f"the buffer has ContactOptions.slots_per_node = {m.slots}; raise it to at least "
                f"{int(st[STATUS_NEEDED_SLOTS])}")
        if flags & STATUS_CELL_OVERFLOW:
            raise BufferOverflowError(
                f"broadphase grid cell capacity overflowed: a cell needed {int(st[STATUS_NEEDED_CELL])} segments, "
                f"ContactOptions.cell_capacity = {m.cell_capacity}; raise it to at least "
                f"{int(st[STATUS_NEEDED_CELL])}")
        if flags & STATUS_EVENT_OVERFLOW:
            raise BufferOverflowError(f"the bond breakage event log (capacity {m.n_bonds}) overflowed")

    # -- diagnostics --------------------------------------------------------------------------
    def rebuilds(self, state) -> int:
        from .kernels.types import STATUS_REBUILDS

        return int(state.status.numpy()[STATUS_REBUILDS])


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
