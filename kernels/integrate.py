"""Explicit time integration (symplectic Euler) of rigid bodies and driven walls.

Dynamic bodies: v += (F/m + g) dt, omega += tau/I dt, then x += v dt, theta += omega dt.
Walls (kinematic bodies) follow their control: each translational degree of freedom is either
velocity-driven (the imposed velocity) or force-driven (a stress servo: the wall has a mass M
and obeys M dv/dt = F_contact + F_target - c (v - v_ref), v_ref the wall's velocity averaged over
a follow time, or 0). Rotation of walls is always imposed.

The kernel also: keeps the last step's resultant force per body (the wall reactions that scenes
record) and its running sum (for means over a record), zeroes the accumulator for the next
step, wraps positions across a periodic seam, flags non-finite or runaway bodies, and turns the
body's node frames to its new angle (a body's own thread: the cosine and sine once per body, not
once per node, and nothing for a body that did not turn, such as a wall). ``finish_step`` (one
thread) does the step's
housekeeping: it counts a grid rebuild, lowers the broadphase's rebuild flag and advances the
device step counter and clock. That kernel ends the step rather than beginning the next one:
every kernel of a step reads the number of the step it is working on (breakage events and
error messages carry it), and the first step of a fresh state must see the rebuild flag its
State was made with (raised: no grid exists yet; a restored state carries its saved grid and
flag).
"""


import functools

import warp as wp

from .broadphase import grid_struct
from .data import structs_for, waits
from .types import KERNEL_OPTIONS, Status, StatusEntry, WallMode, types_for


@functools.cache
def control_structs(precision: str):
    T = types_for(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.struct
    class WallDrive:
        """What a scene drives, per body (Control); meaningful for walls only."""

        velocity: wp.array(dtype=vec3)  # imposed (vx, vy, omega), m/s, m/s, rad/s
        mode: wp.array(dtype=wp.int32)  # WallMode bits: which of x, y are force-driven
        force: wp.array(dtype=vec2)  # servo target force, N/m
        mass: wp.array(dtype=scalar)  # servo mass, kg/m
        damping: wp.array(dtype=scalar)  # servo damper, N s/m per m
        follow_time: wp.array(dtype=scalar)  # time constant of the damper's reference velocity, s

    @wp.struct
    class Motion:
        """Constants of the integration (model)."""

        gravity: vec2  # m/s^2
        period_x0: scalar  # left end of the period, m
        period: scalar  # period along x, m
        runaway_step: scalar  # a free body moving more than this in one step is an error, m

    return WallDrive, Motion


@functools.cache
def build(precision: str, periodic: bool, batched: bool = False):
    T = types_for(precision)
    S = structs_for(precision)
    Grid, _ = grid_struct(precision)
    WallDrive, Motion = control_structs(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.func
    def wall_velocity(b: int, v: vec3, f: vec3, drive: WallDrive, body: S.BodyState, dt: scalar):
        """A wall's new velocity: imposed, or servo-driven on its force-driven axes (and the
        update of the damper's slow reference velocity)."""
        mode = drive.mode[b]
        imposed = drive.velocity[b]
        vx = imposed[0]
        vy = imposed[1]
        target = drive.force[b]
        # The damper acts on the wall's velocity relative to its own slow mean velocity (an
        # exponential average over follow_time): it damps ringing, but a wall that must keep
        # moving (riding a dilating gouge) is not resisted, so it does not bias the force by
        # c v. follow_time = 0 keeps the reference at rest (plain damper).
        ref = body.wall_v_ref[b]
        if (mode & int(WallMode.FORCE_X)) != 0:
            vx = v[0] + (f[0] + target[0] - drive.damping[b] * (v[0] - ref[0])) / drive.mass[b] * dt
        if (mode & int(WallMode.FORCE_Y)) != 0:
            vy = v[1] + (f[1] + target[1] - drive.damping[b] * (v[1] - ref[1])) / drive.mass[b] * dt
        v = vec3(vx, vy, imposed[2])
        tf = drive.follow_time[b]
        if tf > scalar(0.0):
            w = wp.min(dt / tf, scalar(1.0))
            body.wall_v_ref[b] = ref + (v - ref) * w
        return v

    @wp.func
    def wrap_periodic(q: vec3, kinematic: int, motion: Motion):
        """Free bodies wrap into [x0, x0 + period); walls (which span the period) are only kept
        near the domain, without a jump in their reactions."""
        period_x0 = motion.period_x0
        period = motion.period
        if kinematic == 0:
            r = wp.mod(q[0] - period_x0, period)  # keeps the sign of its argument
            if r < scalar(0.0):
                r = r + period
            if r >= period:
                r = r - period
            q = vec3(period_x0 + r, q[1], q[2])
        else:
            if q[0] - period_x0 > scalar(1.5) * period:
                q = vec3(q[0] - period, q[1], q[2])
            if q[0] - period_x0 < scalar(-0.5) * period:
                q = vec3(q[0] + period, q[1], q[2])
        return q

    @wp.func
    def flag_bad_body(b: int, w: int, q: vec3, v: vec3, kinematic: int, motion: Motion, dt: scalar,
                      info: S.StepInfo):
        if not (wp.isfinite(q) and wp.isfinite(v)):
            flag = int(Status.NONFINITE)
            if (wp.atomic_or(info.status, 0, flag) & flag) == 0:
                info.status[StatusEntry.BAD_BODY] = b
                info.status[StatusEntry.BAD_STEP] = info.step_index[w]
        elif kinematic == 0 and wp.sqrt(v[0] * v[0] + v[1] * v[1]) * dt > motion.runaway_step:
            if (wp.atomic_or(info.status, 0, int(Status.RUNAWAY)) & int(Status.RUNAWAY | Status.NONFINITE)) == 0:
                info.status[StatusEntry.BAD_BODY] = b
                info.status[StatusEntry.BAD_STEP] = info.step_index[w]

    @wp.kernel(**KERNEL_OPTIONS)
    def integrate(bodies: S.Bodies, contour: S.Contour, motions: wp.array(dtype=Motion), dts: wp.array(dtype=scalar),
                  drive: WallDrive, body: S.BodyState, frames: S.NodeFrames, info: S.StepInfo):
        b = wp.tid()
        w = bodies.world[b]
        if wp.static(batched):
            if waits(info, w):
                return
        motion = motions[w]
        dt = dts[w]
        f = body.f[b]
        body.f_last[b] = f
        body.f_sum[b] = body.f_sum[b] + f  # a record's mean force (State.mean_force)
        body.f[b] = vec3(scalar(0.0), scalar(0.0), scalar(0.0))
        q = body.q[b]
        th_before = q[2]
        v = body.qd[b]
        kinematic = bodies.kinematic[b]
        if kinematic != 0:
            v = wall_velocity(b, v, f, drive, body, dt)
        else:
            im = bodies.inv_mass[b]
            gravity = motion.gravity
            v = vec3(
                v[0] + (f[0] * im + gravity[0]) * dt,
                v[1] + (f[1] * im + gravity[1]) * dt,
                v[2] + f[2] * bodies.inv_inertia[b] * dt,
            )
        q = q + v * dt
        if wp.static(periodic):
            q = wrap_periodic(q, kinematic, motion)
        body.q[b] = q
        body.qd[b] = v
        flag_bad_body(b, w, q, v, kinematic, motion, dt, info)
        # The node frames depend on the angle only: a body whose angle did not change keeps
        # them as they are (bit for bit what turning them by the same angle would give).
        if q[2] != th_before:
            turn_nodes(contour, b, q[2], frames)

    @wp.func
    def node_frame(contour: S.Contour, i: int, c: scalar, s: scalar, frames: S.NodeFrames):
        """Node i's world offset from its centroid and its vertex normal, its body turned to the
        angle whose cosine and sine are c and s."""
        r = contour.node_local[i]
        frames.offset[i] = vec2(c * r[0] - s * r[1], s * r[0] + c * r[1])
        nl = contour.node_normal_local[i]
        frames.normal[i] = vec2(c * nl[0] - s * nl[1], s * nl[0] + c * nl[1])

    @wp.func
    def turn_nodes(contour: S.Contour, b: int, th: scalar, frames: S.NodeFrames):
        """The frames of body b's nodes at angle th (rad)."""
        c = wp.cos(th)
        s = wp.sin(th)
        first = contour.body_node_first[b]
        for i in range(first, first + contour.body_node_count[b]):
            node_frame(contour, i, c, s, frames)

    @wp.kernel(**KERNEL_OPTIONS)
    def update_node_frames(contour: S.Contour, body_q: wp.array(dtype=vec3), frames: S.NodeFrames):
        """Every node's frame at the poses body_q, one thread per node (a State's frames outside
        a step: the initial poses, a pose edited by hand). A step turns them in ``integrate``."""
        i = wp.tid()
        th = body_q[contour.node_body[i]][2]
        node_frame(contour, i, wp.cos(th), wp.sin(th), frames)

    @wp.kernel(**KERNEL_OPTIONS)
    def finish_step(dts: wp.array(dtype=scalar), grid: Grid, info: S.StepInfo):
        """The step's housekeeping, one thread: count a step with a grid rebuild (of any
        world), lower the flags, advance each world's step counter and clock (a world that
        waits keeps all of them as they are)."""
        rebuilt = int(0)
        for w in range(dts.shape[0]):
            if wp.static(batched):
                if waits(info, w):
                    continue
            if grid.rebuild_flag[w] != 0:
                rebuilt = 1
                grid.rebuild_count[w] = grid.rebuild_count[w] + 1
            grid.rebuild_flag[w] = 0
            info.sim_time[w] = info.sim_time[w] + dts[w]
            info.step_index[w] = info.step_index[w] + 1
        info.status[StatusEntry.REBUILDS] = info.status[StatusEntry.REBUILDS] + rebuilt
        grid.rebuild_any[0] = 0

    return integrate, update_node_frames, finish_step


def launch(model, state, control, dt, record: bool = False) -> list:
    """Integrate the bodies (turning their node frames) and finish the step (two launches); dt:
    the time step of each world, s (a device array)."""
    integ, _, finish = build(model.precision, model.periodic, model.n_worlds > 1)
    s_dt = dt
    args = [
        (integ, model.n_bodies, [model.data.bodies, model.data.contour, model.data.motions, s_dt, control.drive_data(),
                                 state.body_data(), state.frames_data(), state.info_data()]),
        (finish, 1, [s_dt, state.contacts.grid_data(), state.info_data()]),
    ]
    cmds = [wp.launch(k, dim=n, inputs=i, device=model.device, record_cmd=record) for k, n, i in args]
    return cmds if record else []


def node_frames(model, body_q, frames) -> None:
    """Node frames (a NodeFrames struct) at the poses ``body_q``, no step taken: the same kernel
    a step runs, so the result is bit for bit what a step would give."""
    _, frames_kernel, _ = build(model.precision, model.periodic)
    wp.launch(frames_kernel, dim=model.n_nodes, inputs=[model.data.contour, body_q, frames], device=model.device)


def update_node_frames(model, state) -> None:
    """A state's node frames at its current poses (after editing body_q by hand)."""
    node_frames(model, state.body_q, state.frames_data())
