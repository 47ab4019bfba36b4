"""The arrays that travel together through the stages, as Warp structs (one set per precision).

A struct here is only a bundle of references to arrays (and a few constants) that Model, State
and Contacts own; building one copies nothing. Kernels take a handful of these instead of
dozens of positional arrays, so two arrays of the same type cannot be swapped silently at a
launch. Stage-specific bundles live beside their kernels (the grid in broadphase.py, the
per-step candidates in narrowphase.py, the law's constants in contact_law.py, the wall drives
in integrate.py); the ones several stages share are here:

- ``Contour``: the body-frame contour of every body (model, static);
- ``Bodies``: per-body mass properties and the wall flag (model, static);
- ``BodyState``: poses, velocities and forces (state);
- ``NodeFrames``: each node's world offset from its centroid and its vertex normal (state);
- ``Slots``: the contact history, ``slots`` entries per node (state);
- ``Bonds``: the bond table (model) with the intact flags (state);
- ``EventLog``: the bond-breakage log (state);
- ``StepInfo``: the device step counter and clock, the status word and the smallest gap (state).

(No ``from __future__ import annotations`` in kernel modules: Warp reads these annotations as
real types.)
"""

import functools
from types import SimpleNamespace
from typing import Any

import warp as wp

from .types import Status, types_for


@functools.cache
def structs_for(precision: str) -> SimpleNamespace:
    """The shared structs of one precision mode ("float64" or "float32")."""
    T = types_for(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.struct
    class Contour:
        """Contour nodes and the segment each starts, in the body frame (index = node id)."""

        node_body: wp.array(dtype=wp.int32)  # body of each node
        node_prev: wp.array(dtype=wp.int32)  # previous node of the same body (CCW order)
        node_next: wp.array(dtype=wp.int32)  # next node: segment k runs from node k to node_next[k]
        node_local: wp.array(dtype=vec2)  # node position relative to the centroid at angle 0, m
        node_normal_local: wp.array(dtype=vec2)  # outward vertex normal at angle 0 (unit)
        seg_active: wp.array(dtype=wp.int32)  # 0 for the seam edges of a periodic wall
        seg_length: wp.array(dtype=scalar)  # m (0 where inactive)
        body_node_first: wp.array(dtype=wp.int32)  # first node of each body (a body's nodes are consecutive)
        body_node_count: wp.array(dtype=wp.int32)  # nodes of each body

    @wp.struct
    class Bodies:
        inv_mass: wp.array(dtype=scalar)  # 1/(kg/m), 0 for walls
        inv_inertia: wp.array(dtype=scalar)  # 1/(kg m), 0 for walls
        kinematic: wp.array(dtype=wp.int32)  # 1 for walls
        radius: wp.array(dtype=scalar)  # largest centroid-to-node distance, m
        world: wp.array(dtype=wp.int32)  # the world of each body (0 in a single scene; see Model.batch)

    @wp.struct
    class BodyState:
        q: wp.array(dtype=vec3)  # pose (x, y, theta), m, m, rad
        qd: wp.array(dtype=vec3)  # velocity (vx, vy, omega), m/s, m/s, rad/s
        f: wp.array(dtype=vec3)  # force accumulator of this step (fx, fy, torque), N/m, N/m, N
        f_last: wp.array(dtype=vec3)  # last step's resultant (the wall reactions scenes record)
        f_sum: wp.array(dtype=vec3)  # sum of the resultants since State.reset_mean_force
        wall_v_ref: wp.array(dtype=vec3)  # a servo wall's slow mean velocity, m/s

    @wp.struct
    class NodeFrames:
        offset: wp.array(dtype=vec2)  # node position relative to its body's centroid (world axes), m
        normal: wp.array(dtype=vec2)  # outward vertex normal (world axes, unit)

    @wp.struct
    class Slots:
        """Committed contact history: ``slots`` entries per node, one per partner body."""

        partner: wp.array(dtype=wp.int32)  # partner body, -1 for an empty slot
        tangential: wp.array(dtype=scalar)  # elastic tangential gap of a free contact, m
        bond: wp.array(dtype=wp.int32)  # intact bond id, -1 for none
        fn: wp.array(dtype=scalar)  # last normal force, N/m, compression positive
        ft: wp.array(dtype=scalar)  # last tangential force, N/m
        lc: wp.array(dtype=scalar)  # last contact length, m (0: no force)
        gap: wp.array(dtype=scalar)  # last gap, m (a deep jump is a far side, not a contact)
        wedge: wp.array(dtype=wp.int32)  # the half a free contact's length leaves out: 1 prev, 2 next, 0 none

    @wp.struct
    class Bonds:
        segment: wp.array(dtype=wp.int32)  # the partner segment each bond was made on
        gap0: wp.array(dtype=scalar)  # reference gap, m
        lc: wp.array(dtype=scalar)  # contact length fixed when the bond was made, m
        wedge: wp.array(dtype=wp.int32)  # the half that length leaves out (1 prev, 2 next, 0 none)
        xi0: wp.array(dtype=scalar)  # initial projection along the bond's segment, m
        intact: wp.array(dtype=wp.int32)  # 1 intact, 0 broken (state)

    @wp.struct
    class EventLog:
        count: wp.array(dtype=wp.int32)  # events so far (may exceed the capacity: overflow)
        bond: wp.array(dtype=wp.int32)
        step: wp.array(dtype=wp.int32)
        mode: wp.array(dtype=wp.int32)  # a BreakMode

    @wp.struct
    class StepInfo:
        step_index: wp.array(dtype=wp.int32)  # steps taken by each world
        step_until: wp.array(dtype=wp.int32)  # each world waits (frozen) once it has taken this many
        sim_time: wp.array(dtype=scalar)  # simulated time of each world, s
        status: wp.array(dtype=wp.int32)  # the status word (see types.StatusEntry)
        min_gap: wp.array(dtype=scalar)  # smallest gap of an active contact so far in each world, m

    return SimpleNamespace(Contour=Contour, Bodies=Bodies, BodyState=BodyState, NodeFrames=NodeFrames, Slots=Slots,
                           Bonds=Bonds, EventLog=EventLog, StepInfo=StepInfo)


def fill(instance, **values):
    """Set the fields of a fresh struct instance (arrays and constants) and return it; a field
    left unset would reach the kernel as a null array, so every field must be given."""
    for name, value in values.items():
        setattr(instance, name, value)
    declared = instance._cls.vars  # the struct's declared fields (Warp's Struct)
    missing = [name for name in declared if name not in values]
    unknown = [name for name in values if name not in declared]
    if missing or unknown:
        raise ValueError(f"{instance._cls.key}: fields not set {missing}, unknown fields {unknown}")
    return instance


@wp.func
def waits(info: Any, w: int):
    """World w has reached the step its batch told it to stop at: it is frozen this step (no
    detection, force, motion or clock), while the other worlds of the batch catch up. Only the
    batched variants of the kernels ask (``batched`` in their builds): a single scene pays
    nothing for it."""
    return info.step_index[w] >= info.step_until[w]


@wp.func
def log_break(log: Any, bond: int, mode: int, step: int, status: wp.array(dtype=wp.int32)):
    """Append one breakage event (log: an EventLog of either precision); a full log sets
    Status.EVENT_OVERFLOW instead (the log holds one row per bond, so only a bug fills it)."""
    ev = wp.atomic_add(log.count, 0, 1)
    if ev < log.bond.shape[0]:
        log.bond[ev] = bond
        log.step[ev] = step
        log.mode[ev] = mode
    else:
        wp.atomic_or(status, 0, int(Status.EVENT_OVERFLOW))
