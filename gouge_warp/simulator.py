"""Simulator: the step (broadphase -> narrowphase -> contact law -> integrate), the time-step
estimate, and the status word turned into Python exceptions.

A step is a fixed sequence of kernel launches with no host read, no allocation and no Python
branch on device values, so it is captured once in a graph and replayed: a CUDA graph, or on
the CPU Warp's captured launch list (replayed in C++), where the rebuild's launches sit in a
conditional node on the grid's rebuild flag. The host reads the status word every
``check_interval`` steps.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .errors import BufferOverflowError, InstabilityError
from .kernels import broadphase, contact_law, integrate, narrowphase
from .kernels.types import Status, StatusEntry

GRAPH_STEPS = 16  # steps per captured graph


class Simulator:
    """Steps a Model's State under a Control.

    dt: time step in s; None means ``dt_safety * model.dt_critical``. A batched model
    (Model.batch) steps each world with its own time step: dt is then one value per world (or
    None: each world's dt_safety times its own critical step), and ``self.dt`` that tuple.
    dt_safety: fraction of the critical step estimate, in (0, 1]; larger values are refused.
    check_interval: steps between host reads of the status word (overflows, blow-ups).
    use_graph: capture ``graph_steps`` steps in a graph and replay it (a CUDA graph, or on the CPU
        Warp's captured launch list, replayed in C++: 0.3-0.7 us a launch instead of 5-10 us
        from Python, benchmarks/launch_cost.py); False replays recorded launches from Python.
    conditional_rebuild: the rebuild's launches in a conditional graph node, run only on a
        rebuild step (None: on the CPU, not on CUDA).
    graph_steps: steps per captured graph (default GRAPH_STEPS = 16); n steps replay n //
        graph_steps large graphs and the rest one-step graphs.
    """

    def __init__(self, model, dt: float | None = None, dt_safety: float = 0.7, check_interval: int = 200,
                 use_graph: bool = True, conditional_rebuild: bool | None = None, graph_steps: int = GRAPH_STEPS):
        if not (isinstance(dt_safety, (int, float)) and math.isfinite(dt_safety) and 0 < dt_safety <= 1.0):
            raise ValueError(f"dt_safety must be in (0, 1] (fraction of the critical time step), got {dt_safety!r}")
        if not (isinstance(check_interval, (int, np.integer)) and check_interval >= 1):
            raise ValueError(f"check_interval must be an integer >= 1, got {check_interval!r}")
        self.model = model
        self.dt_safety = float(dt_safety)
        if getattr(model, "n_worlds", 1) > 1:
            if dt is None:
                dt = [self.dt_safety * c for c in model.world_dt_critical]
            if len(dt) != model.n_worlds:
                raise ValueError(f"dt must give one time step per world ({model.n_worlds}), got {len(dt)}")
            self.dt = tuple(self.validate_dt(d, w) for w, d in enumerate(dt))
        else:
            if dt is None:
                dt = self.dt_safety * model.dt_critical
            if isinstance(dt, (tuple, list)) and len(dt) == 1:  # (a batch of one world)
                dt = dt[0]
            self.dt = self.validate_dt(dt)
        self.check_interval = int(check_interval)
        self.use_graph = bool(use_graph)
        if not (isinstance(graph_steps, (int, np.integer)) and 1 <= graph_steps <= 4096):
            raise ValueError(f"graph_steps must be an integer in [1, 4096] (steps per captured graph), got {graph_steps!r}")
        self.graph_steps = int(graph_steps)
        # A conditional graph node for the rebuild's launches: on the CPU (Warp's own graph replay
        # evaluates it); on CUDA only when asked (conditional nodes need a recent driver, and
        # whether they pay there is not measured yet: benchmarks/throughput.py --conditional).
        if conditional_rebuild is None:
            conditional_rebuild = model.device == "cpu"
        self.conditional_rebuild = bool(conditional_rebuild)
        self._cache: dict = {}

    def validate_dt(self, dt, world: int | None = None):
        """dt checked against the critical step (a batched model: a tuple, one per world, or
        ``world``'s own)."""
        m = self.model
        if getattr(m, "n_worlds", 1) > 1 and world is None:
            if not (isinstance(dt, (tuple, list)) and len(dt) == m.n_worlds):
                raise ValueError(f"dt of a batched model must give one time step per world ({m.n_worlds}), got {dt!r}")
            return tuple(self.validate_dt(d, w) for w, d in enumerate(dt))
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive time step in s, got {dt!r}")
        if world is not None and m.n_worlds > 1:
            crit = m.world_dt_critical[world]
            if dt > crit:
                raise ValueError(f"dt = {dt:.3e} s of world {world} exceeds its critical time step estimate "
                                 f"{crit:.3e} s; use dt <= {crit:.3e} s or dt_safety <= 1")
            return float(dt)
        if dt > m.dt_critical:
            raise ValueError(
                f"dt = {dt:.3e} s exceeds the critical time step estimate {m.dt_critical:.3e} s "
                f"(set by {m.body_names[m.dt_critical_body]}: mass and contact stiffness); "
                f"use dt <= {m.dt_critical:.3e} s or dt_safety <= 1")
        return float(dt)

    # -- the step ---------------------------------------------------------------------------
    def _dt_array(self, dt):
        """The device array of each world's time step (kernels index it by world); one per dt,
        kept so that recorded and captured launches stay valid."""
        key = ("dt", dt)
        if key not in self._cache:
            m = self.model
            values = list(dt) if isinstance(dt, tuple) else [dt]
            self._cache[key] = wp.array(values, dtype=m.types.scalar, device=m.device)
        return self._cache[key]

    def _launch_step(self, state, control, dt, record: bool = False) -> list:
        """Every launch of one step, in order (each stage module owns its launches); recorded
        commands when ``record``."""
        grid, rest = self._stage_launches(state, control, dt, record)
        return grid + rest

    def _stage_launches(self, state, control, dt, record: bool = False) -> tuple[list, list]:
        """The broadphase's launches (the check first; the others do nothing on a step without a
        rebuild) and the rest of the step's."""
        m = self.model
        dt = self._dt_array(dt)
        return broadphase.launch(m, state, record), (
            narrowphase.launch(m, state, record) + contact_law.launch(m, state, dt, record)
            + integrate.launch(m, state, control, dt, record))

    def _runner(self, state, control, dt: float):
        key = (id(state), id(control), dt)
        runner = self._cache.get(key)
        if runner is None:
            dev = self.model.device
            if self.use_graph:
                # Record every launch first: that compiles and loads each kernel before the capture
                # (no module load inside a graph) without running one.
                grid, rest = self._stage_launches(state, control, dt, record=True)
                wp.synchronize_device(dev)
                check, rebuild = grid[0], grid[1:]
                flag = state.contacts.rebuild_any
                conditional = self.conditional_rebuild

                def one_step():
                    if not conditional:  # (on CUDA: the launches the graph was always captured from)
                        self._launch_step(state, control, dt)
                        return
                    check.launch()
                    # the rebuild's launches (clear, bin, node lists) only on a rebuild step: on
                    # the others they would run a thread per cell or node only to return at once
                    # (8 % of the quick disc's step on the CPU); same kernels, same results
                    wp.capture_if(flag, on_true=lambda: [cmd.launch() for cmd in rebuild])
                    for cmd in rest:
                        cmd.launch()

                graphs = {}
                big = self.graph_steps
                for k in sorted({big, 1}, reverse=True):  # one graph of many steps amortises the replay call
                    with wp.ScopedCapture(device=dev, force_module_load=False) as cap:
                        for _ in range(k):
                            one_step()
                    graphs[k] = cap.graph

                def runner(n, graphs=graphs):
                    for _ in range(n // big):
                        wp.capture_launch(graphs[big])
                    for _ in range(n % big):
                        wp.capture_launch(graphs[1])
            elif dev == "cpu":
                # Replayed recorded launches (use_graph=False): the broadphase's rebuild flag is host
                # memory, read for free after the check, so the rebuild's launches are skipped on
                # the steps without one, as the graph's conditional does.
                grid, rest = self._stage_launches(state, control, dt, record=True)
                check, rebuild = grid[0], grid[1:]
                flag = state.contacts.rebuild_any.numpy()  # (a view of the device array)

                def runner(n, check=check, rebuild=rebuild, rest=rest, flag=flag):
                    for _ in range(n):
                        check.launch()
                        if flag[0] != 0:
                            for cmd in rebuild:
                                cmd.launch()
                        for cmd in rest:
                            cmd.launch()
            else:
                cmds = self._launch_step(state, control, dt, record=True)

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
        flags = Status(int(st[StatusEntry.FLAGS]))
        if not flags:
            return
        m = self.model
        if flags & (Status.NONFINITE | Status.RUNAWAY | Status.DEEP_PENETRATION):
            # the bad body's own scene (a batched model: its world's model, numbering and dt)
            b = int(st[StatusEntry.BAD_BODY])
            dt, where = self.dt, ""
            if getattr(m, "n_worlds", 1) > 1:
                w = int(m.body_world_np[b])
                m, dt, b, where = m.members[w], self.dt[w], b - int(m.starts.body[w]), f"world {w}: "
            who = f"{where}{m.body_names[b]} (body {b})"
        if flags & Status.NONFINITE or flags & Status.RUNAWAY:
            what = "a non-finite pose or velocity" if flags & Status.NONFINITE else (
                f"a displacement above {m.runaway_step:.3g} m in one step")
            raise InstabilityError(
                f"{who} showed {what} at step {int(st[StatusEntry.BAD_STEP])}: the integration "
                f"blew up. Likely causes: dt = {dt:.3e} s too large for the stiffest contact (critical estimate "
                f"{m.dt_critical:.3e} s), a deep initial overlap, or an imposed wall velocity that is too fast")
        if flags & Status.DEEP_PENETRATION:
            raise InstabilityError(
                f"{who}: a contact overlap exceeded the limit "
                f"({m.overlap_limit:.3g} m, ContactOptions.overlap_fraction = {m.options.overlap_fraction:g} of the median subgrain size) at step {int(st[StatusEntry.BAD_STEP])}: "
                f"the next steps could tunnel through. "
                f"Likely causes: a loading velocity too fast for the contact stiffness, dt = {dt:.3e} s too "
                f"large, or an initial overlap; or a slow, loaded contact that its law resists as it should "
                f"(a force chain: its overlap grows by little a step), which a larger guard lets through "
                f"unchanged: `gouge-warp resume RUN_DIR --set overlap_fraction=0.4` (at most 0.5) goes on "
                f"from the last checkpoint")
        if flags & Status.SLOT_OVERFLOW:
            raise BufferOverflowError(
                f"contact slots per node overflowed: a node touched {int(st[StatusEntry.NEEDED_SLOTS])} partner bodies, "
                f"the buffer has ContactOptions.slots_per_node = {m.slots}; raise it to at least "
                f"{int(st[StatusEntry.NEEDED_SLOTS])}")
        if flags & Status.CELL_OVERFLOW:
            raise BufferOverflowError(
                f"broadphase grid cell capacity overflowed: a cell needed {int(st[StatusEntry.NEEDED_CELL])} segments, "
                f"ContactOptions.cell_capacity = {m.cell_capacity}; raise it to at least "
                f"{int(st[StatusEntry.NEEDED_CELL])}{self._outside_grid_hint(state)}")
        if flags & Status.EVENT_OVERFLOW:
            raise BufferOverflowError(f"the bond breakage event log (capacity {m.n_bonds}) overflowed")

    def _outside_grid_hint(self, state) -> str:
        """The overflow message's second half where bodies have left the grid (their cells at its
        edge fill up): how many, and where, so the fix is the domain, not the capacity."""
        q = state.body_q.numpy()
        m = self.model
        worlds = m.members if getattr(m, "n_worlds", 1) > 1 else [m]
        parts = []
        for w, mw in enumerate(worlds):
            b0 = int(m.starts.body[w]) if len(worlds) > 1 else 0
            out = mw.bodies_outside_grid(q[b0:b0 + mw.n_bodies])
            if len(out):
                where = f"world {w}: " if len(worlds) > 1 else ""
                x0, y0 = mw.grid_origin
                parts.append(f"{where}{len(out)} bodies (first: {mw.body_names[out[0]]}) lie outside the grid's extent "
                             f"x [{x0:.4g}, {x0 + mw.nx * mw.cell_size:.4g}] m, y [{y0:.4g}, "
                             f"{y0 + mw.ny * mw.cell_size:.4g}] m")
        if not parts:
            return ""
        return ("; but " + "; ".join(parts) + ": they crowd the edge cells, so a larger domain "
                "(ModelBuilder.set_domain) or an earlier end of the run is the fix, not a larger capacity")

    # -- diagnostics --------------------------------------------------------------------------
    def rebuilds(self, state) -> int:
        return int(state.status.numpy()[StatusEntry.REBUILDS])
