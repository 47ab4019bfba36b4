"""State (what a step reads and writes) and Control (what a scene drives).

State holds, on the model's device:
- body poses q = (x, y, theta) in m and rad, velocities qd = (vx, vy, omega) in m/s and rad/s,
  the force accumulator f = (fx, fy, torque) in N/m and N (per metre of depth) and the last
  step's resultant f_last (wall reactions are read from it);
- contact history: per node, ``slots`` slots of (partner body, tangential gap in m, bond id),
  plus the last step's contact forces (normal, tangential, N/m) and contact lengths (m);
- bond flags (1 intact, 0 broken) and the breakage event log (bond id, step, mode);
- the broadphase grid, the device step counter and clock, and the status word.
Every thread owns its own element (a body, a node's slots), so the step updates State in place.

Control holds per-body wall drives: imposed velocity (vx, vy, omega), which translational
degrees of freedom are force-driven, the target force on them (N/m), the servo mass (kg/m) and
viscous damping (N s/m per m) and the damper's follow time (s). Setters copy to the device; a
captured CUDA graph sees new values.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .kernels.integrate import MODE_FORCE_X, MODE_FORCE_Y
from .kernels.types import STATUS_SIZE

# State arrays a checkpoint must hold to continue a run identically (everything a step reads).
HISTORY_FIELDS = (
    "body_q", "body_qd", "body_f", "body_f_last", "body_f_sum", "f_sum_start", "wall_v_ref", "build_q",
    "cell_count", "cell_items", "rebuild_flag",
    "slot_partner", "slot_tangential", "slot_bond", "slot_fn", "slot_ft", "slot_lc", "slot_gap",
    "bond_intact", "event_count", "event_bond", "event_step", "event_mode",
    "step_index", "sim_time", "status", "min_gap", "node_offset", "node_normal",
)


class State:
    def __init__(self, model):
        T = model.types
        d = model.device
        s, v2, v3 = T.scalar, T.vec2, T.vec3
        n, nn, ns = model.n_bodies, model.n_nodes, model.n_nodes * model.slots
        self.model = model
        self.body_q = wp.array(model.q0_np, dtype=v3, device=d)
        self.body_qd = wp.array(model.qd0_np, dtype=v3, device=d)
        self.body_f = wp.zeros(n, dtype=v3, device=d)
        self.body_f_last = wp.zeros(n, dtype=v3, device=d)
        # sum of the resultants since the last reset_mean_force, and the step of that reset
        self.body_f_sum = wp.zeros(n, dtype=v3, device=d)
        self.f_sum_start = wp.zeros(1, dtype=wp.int32, device=d)
        # a servo wall's slowly averaged velocity (m/s), the reference of its damper
        self.wall_v_ref = wp.zeros(n, dtype=v3, device=d)
        self.node_offset = wp.zeros(nn, dtype=v2, device=d)
        self.node_normal = wp.zeros(nn, dtype=v2, device=d)
        # committed contact history
        partner = np.full(ns, -1, dtype=np.int32)
        bond = np.full(ns, -1, dtype=np.int32)
        if model.n_bonds:
            # intact bonds are pre-filled slots, in the order of the bond table
            k_of = np.zeros(len(model.bond_node_np), dtype=np.int64)
            seen: dict[int, int] = {}
            for j, node in enumerate(model.bond_node_np):
                k_of[j] = seen.get(int(node), 0)
                seen[int(node)] = k_of[j] + 1
            sl = model.bond_node_np.astype(np.int64) * model.slots + k_of
            partner[sl] = model.bond_partner_np
            bond[sl] = np.arange(model.n_bonds, dtype=np.int32)
        self.slot_partner = wp.array(partner, dtype=wp.int32, device=d)
        self.slot_tangential = wp.zeros(ns, dtype=s, device=d)
        self.slot_bond = wp.array(bond, dtype=wp.int32, device=d)
        self.slot_fn = wp.zeros(ns, dtype=s, device=d)
        self.slot_ft = wp.zeros(ns, dtype=s, device=d)
        self.slot_lc = wp.zeros(ns, dtype=s, device=d)
        self.slot_gap = wp.zeros(ns, dtype=s, device=d)  # last step's gap (m): deep jumps are far sides
        # this step's contact candidates (written by the narrowphase, read by the law)
        self.c_partner = wp.full(ns, -1, dtype=wp.int32, device=d)
        self.c_segment = wp.zeros(ns, dtype=wp.int32, device=d)
        self.c_gap = wp.zeros(ns, dtype=s, device=d)
        self.c_normal = wp.zeros(ns, dtype=v2, device=d)
        self.c_arm_b = wp.zeros(ns, dtype=v2, device=d)
        self.c_xi = wp.zeros(ns, dtype=s, device=d)  # projection's distance along the segment (m)
        self.c_tangential = wp.zeros(ns, dtype=s, device=d)
        self.c_lc = wp.zeros(ns, dtype=s, device=d)  # contact length carried by a loaded contact (m), else 0
        self.c_bond = wp.full(ns, -1, dtype=wp.int32, device=d)
        self.c_score = wp.zeros(ns, dtype=s, device=d)
        # bonds and their breakage log (a bond breaks once, so the log never needs more rows)
        nb = max(model.n_bonds, 1)
        self.bond_intact = wp.array(np.ones(nb, dtype=np.int32) * (model.n_bonds > 0), dtype=wp.int32, device=d)
        self.event_count = wp.zeros(1, dtype=wp.int32, device=d)
        self.event_bond = wp.zeros(nb, dtype=wp.int32, device=d)
        self.event_step = wp.zeros(nb, dtype=wp.int32, device=d)
        self.event_mode = wp.zeros(nb, dtype=wp.int32, device=d)
        # broadphase
        self.build_q = wp.array(model.q0_np, dtype=v3, device=d)
        self.cell_count = wp.zeros(model.n_cells, dtype=wp.int32, device=d)
        self.cell_items = wp.zeros(model.n_cells * model.cell_capacity, dtype=wp.int32, device=d)
        self.rebuild_flag = wp.ones(1, dtype=wp.int32, device=d)
        # clock and status
        self.step_index = wp.zeros(1, dtype=wp.int32, device=d)
        self.sim_time = wp.zeros(1, dtype=s, device=d)
        self.status = wp.zeros(STATUS_SIZE, dtype=wp.int32, device=d)
        self.min_gap = wp.array([np.inf], dtype=s, device=d)
        from .simulator import update_node_frames

        update_node_frames(model, self)

    # -- host views ---------------------------------------------------------------------------
    @property
    def step(self) -> int:
        return int(self.step_index.numpy()[0])

    @property
    def time(self) -> float:
        return float(self.sim_time.numpy()[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """Host copies of every history field (what a checkpoint stores)."""
        # .numpy() of a CPU array is a view of live memory: copy
        return {name: getattr(self, name).numpy().copy() for name in HISTORY_FIELDS}

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        """Overwrite the history fields from host arrays (a checkpoint), checking shapes."""
        for name in HISTORY_FIELDS:
            if name not in arrays:
                raise ValueError(f"checkpoint is missing state field {name!r}")
            dst = getattr(self, name)
            src = np.asarray(arrays[name])
            if tuple(src.shape) != tuple(dst.numpy().shape):
                raise ValueError(f"checkpoint field {name!r} has shape {src.shape}, the model needs {dst.shape}")
            dst.assign(wp.array(src, dtype=dst.dtype, device=dst.device))

    def mean_force(self) -> np.ndarray:
        """Mean resultant (fx, fy, torque) of every body over the steps since the last
        reset_mean_force (N/m, N): a wall's reaction averaged over a record, not one step's."""
        n = self.step - int(self.f_sum_start.numpy()[0])
        total = self.body_f_sum.numpy().astype(np.float64)
        return total / n if n > 0 else self.body_f_last.numpy().astype(np.float64)

    def reset_mean_force(self) -> None:
        self.body_f_sum.zero_()
        self.f_sum_start.assign(np.array([self.step], dtype=np.int32))

    def breakage_events(self) -> dict[str, np.ndarray]:
        """The breakage log so far: bond id, step and mode (1 tension, 2 shear, 3 lost)."""
        n = min(int(self.event_count.numpy()[0]), self.event_bond.shape[0])
        return dict(bond=self.event_bond.numpy()[:n], step=self.event_step.numpy()[:n],
                    mode=self.event_mode.numpy()[:n])


class Control:
    def __init__(self, model):
        T = model.types
        d = model.device
        n = model.n_bodies
        self.model = model
        self.wall_velocity_np = np.zeros((n, 3))
        for k, motion in enumerate(model.body_motion):
            if motion in ("velocity", "servo"):
                self.wall_velocity_np[k] = model.qd0_np[k]
        self.wall_mode_np = np.zeros(n, dtype=np.int32)
        self.wall_force_np = np.zeros((n, 2))
        self.wall_mass_np = np.ones(n)
        self.wall_damping_np = np.zeros(n)
        self.wall_follow_time_np = np.zeros(n)
        self.wall_velocity = wp.array(self.wall_velocity_np, dtype=T.vec3, device=d)
        self.wall_mode = wp.array(self.wall_mode_np, dtype=wp.int32, device=d)
        self.wall_force = wp.array(self.wall_force_np, dtype=T.vec2, device=d)
        self.wall_mass = wp.array(self.wall_mass_np, dtype=T.scalar, device=d)
        self.wall_damping = wp.array(self.wall_damping_np, dtype=T.scalar, device=d)
        self.wall_follow_time = wp.array(self.wall_follow_time_np, dtype=T.scalar, device=d)

    def _wall(self, body: int) -> None:
        if not (0 <= body < self.model.n_bodies) or self.model.body_kinematic_np[body] == 0:
            raise ValueError(f"body {body} is not a wall")

    def push(self) -> None:
        """Copy the host arrays (*_np) to the device: call after editing them directly."""
        for name in ("wall_velocity", "wall_mode", "wall_force", "wall_mass", "wall_damping", "wall_follow_time"):
            arr = getattr(self, name)
            arr.assign(wp.array(getattr(self, name + "_np"), dtype=arr.dtype, device=arr.device))

    def set_wall_velocity(self, body: int, vx: float = 0.0, vy: float = 0.0, omega: float = 0.0) -> None:
        """Imposed velocity of a wall (m/s, rad/s) on its velocity-driven degrees of freedom."""
        self._wall(body)
        self.wall_velocity_np[body] = (vx, vy, omega)
        self.push()

    def set_servo(self, body: int, force_x: float | None = None, force_y: float | None = None,
                  mass: float | None = None, damping: float = 0.0, follow_time: float = 0.0) -> None:
        """Make a wall's x and/or y translation force-driven with target force (N/m).

        A None force leaves that degree of freedom velocity-driven. mass (kg/m) is the servo
        inertia and damping (N s/m per m) an optional viscous term on the wall's velocity
        relative to its own velocity averaged over follow_time (s; 0: relative to rest):
        M dv/dt = F + F_target - damping (v - v_ref). All are scene choices.
        """
        self._wall(body)
        mode = 0
        if force_x is not None:
            mode |= MODE_FORCE_X
            self.wall_force_np[body, 0] = force_x
        if force_y is not None:
            mode |= MODE_FORCE_Y
            self.wall_force_np[body, 1] = force_y
        if mode and not (mass is not None and mass > 0):
            raise ValueError(f"servo mass of wall {body} must be in (0, inf) kg/m, got {mass!r}")
        self.wall_mode_np[body] = mode
        if mass is not None:
            self.wall_mass_np[body] = mass
        self.wall_damping_np[body] = damping
        self.wall_follow_time_np[body] = follow_time
        self.push()
