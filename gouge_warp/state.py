"""State (what a step reads and writes) and Control (what a scene drives).

State holds, on the model's device:
- body poses q = (x, y, theta) in m and rad, velocities qd = (vx, vy, omega) in m/s and rad/s,
  the force accumulator f = (fx, fy, torque) in N/m and N (per metre of depth) and the last
  step's resultant f_last (wall reactions are read from it);
- the node frames (each node's offset from its centroid and its vertex normal, world axes);
- bond flags (1 intact, 0 broken) and the breakage event log (bond id, step, mode);
- the device step counter and clock, the status word and the smallest gap so far;
- ``contacts`` (gouge_warp/contacts.py): the broadphase grid, the contact history (per node,
  ``slots`` slots of partner body, tangential gap, bond id, last forces, contact length and gap)
  and this step's candidates.
Every thread owns its own element (a body, a node's slots), so the step updates State in place.
Every array is declared once (FIELDS, CONTROL_FIELDS, contacts.FIELDS) with its unit, length
and whether a checkpoint holds it; allocation and checkpoints walk those tables.

Control holds per-body wall drives: imposed velocity (vx, vy, omega), which translational
degrees of freedom are force-driven, the target force on them (N/m), the servo mass (kg/m) and
viscous damping (N s/m per m) and the damper's follow time (s). Setters copy to the device; a
captured CUDA graph sees new values.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .contacts import Contacts
from .declared import Field, allocate, host_arrays, load_host_arrays, warp_dtype
from .kernels.broadphase import remake_node_lists
from .kernels.data import fill, structs_for
from .kernels.integrate import control_structs
from .kernels.types import WallMode

FIELDS = (
    Field("body_q", "vec3", "n_bodies", "m, m, rad", "pose: centroid x, y and angle", init="model:body_q0"),
    Field("body_qd", "vec3", "n_bodies", "m/s, m/s, rad/s", "velocity and angular velocity", init="model:body_qd0"),
    Field("body_f", "vec3", "n_bodies", "N/m, N/m, N", "force and torque accumulated in this step"),
    Field("body_f_last", "vec3", "n_bodies", "N/m, N/m, N", "last step's resultant (wall reactions)"),
    Field("body_f_sum", "vec3", "n_bodies", "N/m, N/m, N", "sum of the step resultants since reset_mean_force"),
    Field("f_sum_start", "int32", "n_worlds", "1", "the step of each world's last reset_mean_force"),
    Field("wall_v_ref", "vec3", "n_bodies", "m/s", "a servo wall's slow mean velocity (its damper's reference)"),
    Field("node_offset", "vec2", "n_nodes", "m", "node position relative to its centroid, world axes",
          init="model:node_offset0"),
    Field("node_normal", "vec2", "n_nodes", "1", "outward vertex normal, world axes", init="model:node_normal0"),
    Field("bond_intact", "int32", "n_bond_rows", "1", "1 intact, 0 broken (one row when there are no bonds)",
          init="model:bond_intact0"),
    Field("event_count", "int32", "one", "1", "bond-breakage events so far"),
    Field("event_bond", "int32", "n_bond_rows", "1", "breakage log: the bond (a bond breaks once: n_bonds rows)"),
    Field("event_step", "int32", "n_bond_rows", "1", "breakage log: the step"),
    Field("event_mode", "int32", "n_bond_rows", "1", "breakage log: the BreakMode"),
    Field("step_index", "int32", "n_worlds", "1", "steps taken (by each world of a batch)"),
    Field("step_until", "int32", "n_worlds", "1", "a world waits, frozen, once it has taken this many steps (a "
          "batch aligns its worlds' records with it; a single scene never waits)", init=2**31 - 1, checkpoint=False),
    Field("sim_time", "scalar", "n_worlds", "s", "simulated time of each world (its own time step)"),
    Field("status", "int32", "status_size", "1", "the status word (kernels/types.py StatusEntry)"),
    Field("min_gap", "scalar", "n_worlds", "m", "smallest gap of an active contact so far, per world",
          init=float("inf")),
)

# the checkpoint datasets of a State: its own fields and its Contacts' (one flat namespace);
# the required ones leave out those an older checkpoint may lack (Field.missing_ok)
HISTORY_FIELDS = tuple(f.name for f in FIELDS if f.checkpoint) + tuple(
    f.name for f in Contacts.FIELDS if f.checkpoint)
REQUIRED_HISTORY_FIELDS = tuple(f.name for f in FIELDS + Contacts.FIELDS if f.checkpoint and not f.missing_ok)


class State:
    """What a step reads and writes (see the module docstring and FIELDS); ``contacts`` holds
    the grid, the contact slots and the candidates. Made by ``model.state()``: clones of the
    model's initial arrays, no kernel."""

    FIELDS = FIELDS

    def __init__(self, model):
        self.model = model
        allocate(self, FIELDS, model)
        self.contacts = Contacts(model)
        self._data: dict = {}

    # -- the structs the kernels take ---------------------------------------------------------
    def _struct(self, key, make):
        if key not in self._data:
            self._data[key] = make(structs_for(self.model.precision))
        return self._data[key]

    def body_data(self):
        return self._struct("body", lambda S: fill(S.BodyState(), q=self.body_q, qd=self.body_qd, f=self.body_f,
                                                  f_last=self.body_f_last, f_sum=self.body_f_sum,
                                                  wall_v_ref=self.wall_v_ref))

    def frames_data(self):
        return self._struct("frames", lambda S: fill(S.NodeFrames(), offset=self.node_offset, normal=self.node_normal))

    def bonds_data(self):
        m = self.model
        return self._struct("bonds", lambda S: fill(S.Bonds(), segment=m.bond_segment, gap0=m.bond_gap0, lc=m.bond_lc,
                                                   wedge=m.bond_wedge, xi0=m.bond_xi0, intact=self.bond_intact))

    def log_data(self):
        return self._struct("log", lambda S: fill(S.EventLog(), count=self.event_count, bond=self.event_bond,
                                                 step=self.event_step, mode=self.event_mode))

    def info_data(self):
        return self._struct("info", lambda S: fill(S.StepInfo(), step_index=self.step_index, step_until=self.step_until,
                                                  sim_time=self.sim_time,
                                                  status=self.status, min_gap=self.min_gap))

    # -- host views ---------------------------------------------------------------------------
    @property
    def step(self) -> int:
        return int(self.step_index.numpy()[0])

    @property
    def time(self) -> float:
        return float(self.sim_time.numpy()[0])

    def arrays(self) -> dict[str, np.ndarray]:
        """Host copies of every checkpointed field, the contacts' included (what a checkpoint stores)."""
        return host_arrays(self, FIELDS) | self.contacts.arrays()

    def load_arrays(self, arrays: dict[str, np.ndarray], new_grid: bool = False) -> None:
        """Overwrite the checkpointed fields from host arrays (a checkpoint), checking shapes.

        new_grid: the model's grid is not the checkpoint's (a resume that changed the overlap
        guard, which sizes the cells): every field but the grid's is loaded, and the first step
        builds the grid afresh from the loaded poses (a rebuild at another step changes no
        force: tests/test_scenes.py)."""
        load_host_arrays(self, FIELDS, arrays)
        self.contacts.load_arrays(arrays, new_grid)
        if new_grid:
            self.contacts.rebuild_flag.fill_(1)
            return
        # the node lists are not stored: made again from the loaded grid and its build's poses
        remake_node_lists(self.model, self)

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


# What a scene drives, per body (meaningful for walls). The host copies (``<name>_np``, float64)
# are the truth; ``push`` copies them to the device arrays the integrator reads.
CONTROL_FIELDS = (
    Field("wall_velocity", "vec3", "n_bodies", "m/s, m/s, rad/s", "imposed velocity of a wall"),
    Field("wall_mode", "int32", "n_bodies", "1", "WallMode bits: which of x, y are force-driven (servo)"),
    Field("wall_force", "vec2", "n_bodies", "N/m", "servo target force"),
    Field("wall_mass", "scalar", "n_bodies", "kg/m", "servo mass"),
    Field("wall_damping", "scalar", "n_bodies", "N s/m per m", "servo damper"),
    Field("wall_follow_time", "scalar", "n_bodies", "s", "time constant of the damper's reference velocity"),
)


class Control:
    """Wall drives (see CONTROL_FIELDS); setters validate and copy to the device, so a
    recorded or captured step sees new values."""

    FIELDS = CONTROL_FIELDS

    def __init__(self, model):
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
        for f in CONTROL_FIELDS:
            setattr(self, f.name, wp.array(getattr(self, f.name + "_np"), dtype=warp_dtype(model.types, f.dtype),
                                           device=model.device))
        self._drive = None

    def drive_data(self):
        """The WallDrive struct the integrator takes (references these arrays)."""
        if self._drive is None:
            WallDrive, _ = control_structs(self.model.precision)
            self._drive = fill(WallDrive(), velocity=self.wall_velocity, mode=self.wall_mode, force=self.wall_force,
                               mass=self.wall_mass, damping=self.wall_damping, follow_time=self.wall_follow_time)
        return self._drive

    def host_arrays(self) -> dict[str, np.ndarray]:
        """Copies of the host arrays, by field name (what a checkpoint stores)."""
        return {f.name: np.array(getattr(self, f.name + "_np")) for f in CONTROL_FIELDS}

    def load_host_arrays(self, arrays) -> None:
        """Overwrite the host arrays from a checkpoint (checking shapes) and push them."""
        for f in CONTROL_FIELDS:
            dst = getattr(self, f.name + "_np")
            src = np.asarray(arrays[f.name])
            if src.shape != dst.shape:
                raise ValueError(f"checkpoint control field {f.name!r} has shape {src.shape}, the model needs {dst.shape}")
            dst[...] = src
        self.push()

    def _wall(self, body: int) -> None:
        if not (0 <= body < self.model.n_bodies) or self.model.body_kinematic_np[body] == 0:
            raise ValueError(f"body {body} is not a wall")

    def push(self) -> None:
        """Copy the host arrays (*_np) to the device: call after editing them directly."""
        for f in CONTROL_FIELDS:
            name = f.name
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
            mode |= WallMode.FORCE_X
            self.wall_force_np[body, 0] = force_x
        if force_y is not None:
            mode |= WallMode.FORCE_Y
            self.wall_force_np[body, 1] = force_y
        if mode and not (mass is not None and mass > 0):
            raise ValueError(f"servo mass of wall {body} must be in (0, inf) kg/m, got {mass!r}")
        self.wall_mode_np[body] = int(mode)
        if mass is not None:
            self.wall_mass_np[body] = mass
        self.wall_damping_np[body] = damping
        self.wall_follow_time_np[body] = follow_time
        self.push()
