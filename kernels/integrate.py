"""Explicit time integration (symplectic Euler) of rigid bodies and driven walls.

Dynamic bodies: v += (F/m + g) dt, omega += tau/I dt, then x += v dt, theta += omega dt.
Walls (kinematic bodies) follow their control: each translational degree of freedom is either
velocity-driven (the imposed velocity) or force-driven (a stress servo: the wall has a mass M
and obeys M dv/dt = F_contact + F_target - c (v - v_ref), v_ref the wall's velocity averaged over
a follow time, or 0). Rotation of walls is always imposed.

The kernel also: keeps the last step's resultant force per body (the wall reactions that scenes
record) and its running sum (for means over a record), zeroes the accumulator for the next
step, wraps positions across a periodic seam, flags non-finite or runaway bodies, and advances
the device-side step counter and clock.
"""


import functools

import warp as wp

from .types import STATUS_BAD_BODY, STATUS_BAD_STEP, STATUS_NONFINITE, STATUS_RUNAWAY, types_for

MODE_FORCE_X = 1
MODE_FORCE_Y = 2


@functools.cache
def build(precision: str, periodic: bool):
    T = types_for(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.kernel(module="unique")
    def integrate(
        # Model:
        body_inv_mass: wp.array(dtype=scalar),
        body_inv_inertia: wp.array(dtype=scalar),
        body_kinematic: wp.array(dtype=wp.int32),
        gravity: vec2,
        period_x0: scalar,
        period: scalar,
        runaway_step: scalar,
        dt: scalar,
        # Control:
        wall_velocity: wp.array(dtype=vec3),
        wall_mode: wp.array(dtype=wp.int32),
        wall_force: wp.array(dtype=vec2),
        wall_mass: wp.array(dtype=scalar),
        wall_damping: wp.array(dtype=scalar),
        wall_follow_time: wp.array(dtype=scalar),
        # State in/out (each thread owns its body):
        body_q: wp.array(dtype=vec3),
        body_qd: wp.array(dtype=vec3),
        body_f: wp.array(dtype=vec3),
        body_f_last: wp.array(dtype=vec3),
        body_f_sum: wp.array(dtype=vec3),
        wall_v_ref: wp.array(dtype=vec3),
        step_index: wp.array(dtype=wp.int32),
        sim_time: wp.array(dtype=scalar),
        status: wp.array(dtype=wp.int32),
    ):
        b = wp.tid()
        f = body_f[b]
        body_f_last[b] = f
        body_f_sum[b] = body_f_sum[b] + f  # a record's mean force (State.mean_force)
        body_f[b] = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        q = body_q[b]
        v = body_qd[b]
        if body_kinematic[b] != 0:
            mode = wall_mode[b]
            imposed = wall_velocity[b]
            vx = imposed[0]
            vy = imposed[1]
            target = wall_force[b]
            # The damper acts on the wall's velocity relative to its own slow mean velocity
            # (an exponential average over wall_follow_time): it damps ringing, but a wall that
            # must keep moving (riding a dilating gouge) is not resisted, so it does not bias the
            # force by c v. wall_follow_time = 0 keeps the reference at rest (plain damper).
            ref = wall_v_ref[b]
            if (mode & MODE_FORCE_X) != 0:
                vx = v[0] + (f[0] + target[0] - wall_damping[b] * (v[0] - ref[0])) / wall_mass[b] * dt
            if (mode & MODE_FORCE_Y) != 0:
                vy = v[1] + (f[1] + target[1] - wall_damping[b] * (v[1] - ref[1])) / wall_mass[b] * dt
            v = vec3(vx, vy, imposed[2])
            tf = wall_follow_time[b]
            if tf > scalar(0.0):
                w = wp.min(dt / tf, scalar(1.0))
                wall_v_ref[b] = ref + (v - ref) * w
        else:
            im = body_inv_mass[b]
            v = vec3(
                v[0] + (f[0] * im + gravity[0]) * dt,
                v[1] + (f[1] * im + gravity[1]) * dt,
                v[2] + f[2] * body_inv_inertia[b] * dt,
            )
        q = q + v * dt
        if wp.static(periodic):
            if body_kinematic[b] == 0:
                r = wp.mod(q[0] - period_x0, period)  # keeps the sign of its argument
                if r < scalar(0.0):
                    r = r + period
                if r >= period:
                    r = r - period
                q = vec3(period_x0 + r, q[1], q[2])
            else:
                # walls span the period: keep them near the domain without a jump
                if q[0] - period_x0 > scalar(1.5) * period:
                    q = vec3(q[0] - period, q[1], q[2])
                if q[0] - period_x0 < scalar(-0.5) * period:
                    q = vec3(q[0] + period, q[1], q[2])
        body_q[b] = q
        body_qd[b] = v
        if not (wp.isfinite(q) and wp.isfinite(v)):
            if (wp.atomic_or(status, 0, STATUS_NONFINITE) & STATUS_NONFINITE) == 0:
                status[STATUS_BAD_BODY] = b
                status[STATUS_BAD_STEP] = step_index[0]
        elif body_kinematic[b] == 0 and wp.sqrt(v[0] * v[0] + v[1] * v[1]) * dt > runaway_step:
            if (wp.atomic_or(status, 0, STATUS_RUNAWAY) & (STATUS_RUNAWAY | STATUS_NONFINITE)) == 0:
                status[STATUS_BAD_BODY] = b
                status[STATUS_BAD_STEP] = step_index[0]

    @wp.kernel(module="unique")
    def update_node_frames(
        # Model:
        node_body: wp.array(dtype=wp.int32),
        node_local: wp.array(dtype=vec2),
        node_normal_local: wp.array(dtype=vec2),
        # State in:
        body_q: wp.array(dtype=vec3),
        dt: scalar,
        # State out:
        node_offset: wp.array(dtype=vec2),
        node_normal: wp.array(dtype=vec2),
        step_index: wp.array(dtype=wp.int32),
        sim_time: wp.array(dtype=scalar),
    ):
        i = wp.tid()
        if i == 0:  # here, not in integrate, whose threads read the step number for messages
            step_index[0] = step_index[0] + 1
            sim_time[0] = sim_time[0] + dt
        th = body_q[node_body[i]][2]
        c = wp.cos(th)
        s = wp.sin(th)
        r = node_local[i]
        node_offset[i] = vec2(c * r[0] - s * r[1], s * r[0] + c * r[1])
        nl = node_normal_local[i]
        node_normal[i] = vec2(c * nl[0] - s * nl[1], s * nl[0] + c * nl[1])

    return integrate, update_node_frames
