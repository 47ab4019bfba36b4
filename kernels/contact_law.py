"""Contact law: free Coulomb contacts and, when the model has bonds, Bonded Mohr-Coulomb.

One thread per node walks its contact slots (one per partner body) and:
- takes the contact length L_c: for an intact bond the length fixed when the bond was made
  (the halves of P's segments that faced that partner at t = 0, Model.bond_lc); for a free
  contact the halves that face the partner, decided only while the contact carries no force
  and kept while it is loaded. Neither switches under load, so the elastic forces derive from a
  potential;
- takes the tangential gap: for a free contact incremental (the relative velocity at the
  contact times dt, summed), for an intact bond total (the projection's travel along its own
  segment since the bond was made);
- evaluates the law (stresses in Pa, compression positive) and the viscous damping; a free
  contact's total normal force is never tensile and its total tangential force stays within
  mu times it;
- adds the force (N/m) on A and the opposite force on B at one contact point midway between P
  and its projection on B.

Per-pass stiffness and strength factors are folded into the constants by the host (laws.py):
with the MELODY convention each pass uses the full k_n, k_t, k_bond and half of T_bond and C_bond.

The bonded branch is compiled only for models that have bonds (``wp.static``): a scene without
bonds runs no bond code.
"""


import functools

import warp as wp

from .data import log_break, structs_for
from .narrowphase import candidates_struct
from .types import BreakMode, Status, StatusEntry, types_for


@functools.cache
def law_struct(precision: str):
    scalar = types_for(precision).scalar

    @wp.struct
    class LawConstants:
        """Per-pass constants of the law (laws.ContactLaw.kernel_constants), SI."""

        slots: int  # contact slots per node
        k_n: scalar  # normal stiffness, Pa/m
        k_t: scalar  # tangential stiffness, Pa/m
        mu: scalar  # friction coefficient
        gamma: scalar  # damping ratio
        k_bond: scalar  # bond stiffness in tension, Pa/m
        t_pass: scalar  # bond tensile strength per pass, Pa
        c_pass: scalar  # bond cohesion per pass, Pa
        overlap_limit: scalar  # deeper overlaps stop the run (tunnelling guard), m

    return LawConstants


@functools.cache
def build(precision: str, bonded: bool):
    T = types_for(precision)
    S = structs_for(precision)
    Candidates = candidates_struct(precision)
    LawConstants = law_struct(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    # (The hot helpers take arrays, not structs: a wp.func receives its arguments by value, and
    # a struct of ten arrays copied for every slot cost the law a fifth of its time on the CPU.)
    @wp.func
    def sees(cand_partner: wp.array(dtype=wp.int32), node: int, slots: int, b: int):
        """1 when ``node`` has body b among this step's contact candidates (within detection)."""
        found = int(0)
        for k in range(slots):
            if cand_partner[node * slots + k] == b:
                found = 1
        return found

    @wp.func
    def free_contact_length(carried_lc: scalar, cand_partner: wp.array(dtype=wp.int32), node_prev: int,
                            node_next: int, len_prev: scalar, len_next: scalar, slots: int, b: int):
        """Contact length of a free contact, m: the halves of P's segments that face the partner
        (a neighbour node that sees the same partner marks its segment as facing; none or both:
        both halves, a corner poking into a face). That rule depends on other nodes, so it is
        applied only while the contact carries no force: a loaded contact keeps the length it
        had (carried_lc), and its elastic force stays the gradient of k lc g^2 / 2 for its
        whole life."""
        lc_free = carried_lc
        if lc_free <= scalar(0.0):
            f_prev = sees(cand_partner, node_prev, slots, b)
            f_next = sees(cand_partner, node_next, slots, b)
            lc_free = scalar(0.5) * (len_prev + len_next)
            if f_prev + f_next == 1:
                lc_free = scalar(0.5) * (scalar(f_prev) * len_prev + scalar(f_next) * len_next)
        return lc_free

    @wp.func
    def point_velocity(qd: vec3, arm: vec2):
        """Velocity of the body point at ``arm`` from the centroid, m/s."""
        return vec2(qd[0] - qd[2] * arm[1], qd[1] + qd[2] * arm[0])

    @wp.func
    def free_stress(gap: scalar, delta_t: scalar, law: LawConstants):
        """Coulomb contact: (sigma_n, sigma_t, elastic tangential gap, active, sliding), Pa and m."""
        zero = scalar(0.0)
        sigma_n = zero
        sigma_t = zero
        active = int(0)
        sliding = int(0)
        if gap < zero:
            active = 1
            sigma_n = -law.k_n * gap
            sigma_t = law.k_t * delta_t
            cap = law.mu * sigma_n
            if wp.abs(sigma_t) > cap:
                sigma_t = wp.sign(sigma_t) * cap
                delta_t = sigma_t / law.k_t
                sliding = 1
        else:
            delta_t = zero
        return sigma_n, sigma_t, delta_t, active, sliding

    @wp.func
    def damped_forces(sigma_n: scalar, sigma_t: scalar, lc: scalar, vn: scalar, vt: scalar, m_eff: scalar,
                      k_norm: scalar, sliding: int, free: int, law: LawConstants):
        """Normal and tangential force (N/m) of an active contact: the springs times L_c plus
        the viscous dampers. A free contact neither glues (its damper must not pull a separating
        pair together) nor exceeds Coulomb with its damper; the elastic history is kept as the
        spring-only rule left it."""
        fn = lc * sigma_n
        ft = lc * sigma_t
        cn = scalar(2.0) * law.gamma * wp.sqrt(m_eff * k_norm * lc)
        fn = fn - cn * vn
        if sliding == 0:
            ct = scalar(2.0) * law.gamma * wp.sqrt(m_eff * law.k_t * lc)
            ft = ft + ct * vt
        if free != 0:
            fn = wp.max(fn, scalar(0.0))
            ft = wp.clamp(ft, -law.mu * fn, law.mu * fn)
        return fn, ft

    @wp.func
    def scatter_pair_force(body_f: wp.array(dtype=vec3), a: int, b: int, force: vec2, arm_a: vec2, arm_b: vec2):
        """The force on A at arm_a and the opposite one on B at arm_b (both from the common
        contact point), with their torques."""
        wp.atomic_add(body_f, a, vec3(force[0], force[1], arm_a[0] * force[1] - arm_a[1] * force[0]))
        wp.atomic_add(body_f, b, vec3(-force[0], -force[1], -(arm_b[0] * force[1] - arm_b[1] * force[0])))

    @wp.kernel(module="unique")
    def contact_law(
        contour: S.Contour,
        bodies: S.Bodies,
        bonds: S.Bonds,
        law: LawConstants,
        dt: scalar,
        body: S.BodyState,
        frames: S.NodeFrames,
        cand: Candidates,
        history: S.Slots,
        log: S.EventLog,
        info: S.StepInfo,
    ):
        i = wp.tid()
        # the arrays of the slot loop as locals: on the CPU an array read through a struct
        # argument inside a loop costs more than one through a local (about 5 % of this kernel)
        cand_partner = cand.partner
        cand_gap = cand.gap
        cand_normal = cand.normal
        cand_arm_b = cand.arm_b
        cand_xi = cand.xi
        cand_tangential = cand.tangential
        cand_lc = cand.lc
        cand_bond = cand.bond
        history_partner = history.partner
        history_tangential = history.tangential
        history_bond = history.bond
        history_fn = history.fn
        history_ft = history.ft
        history_lc = history.lc
        history_gap = history.gap
        body_qd = body.qd
        body_f = body.f
        bonds_lc = bonds.lc
        bonds_gap0 = bonds.gap0
        bonds_xi0 = bonds.xi0
        bonds_intact = bonds.intact
        bodies_inv_mass = bodies.inv_mass
        slots = law.slots
        a = contour.node_body[i]
        ip = contour.node_prev[i]
        inx = contour.node_next[i]
        len_prev = contour.seg_length[ip]
        len_next = contour.seg_length[i]
        arm_a = frames.offset[i]
        qda = body_qd[a]
        zero = scalar(0.0)
        for k in range(slots):
            slot = i * slots + k
            b = cand_partner[slot]
            history_partner[slot] = b
            if b < 0:  # an empty slot
                history_bond[slot] = -1
                history_tangential[slot] = zero
                history_fn[slot] = zero
                history_ft[slot] = zero
                history_lc[slot] = zero
                history_gap[slot] = zero
                continue
            lc_free = free_contact_length(cand_lc[slot], cand_partner, ip, inx, len_prev, len_next, slots, b)
            lc = lc_free
            gap = cand_gap[slot]
            n = cand_normal[slot]
            tang = vec2(-n[1], n[0])
            # One contact point C, midway between P and its projection on B: velocities are
            # compared and the force pair is applied there, so a rigid co-rotation of A and B
            # loads no spring and the pair exerts no net torque (angular momentum is conserved).
            half = scalar(0.5) * gap * n
            arm_ca = arm_a - half
            arm_b = cand_arm_b[slot] + half
            vrel = point_velocity(qda, arm_ca) - point_velocity(body_qd[b], arm_b)
            vn = wp.dot(vrel, n)
            vt = wp.dot(vrel, tang)
            delta_t = cand_tangential[slot] + vt * dt
            m_eff = scalar(1.0) / (bodies_inv_mass[a] + bodies_inv_mass[b])
            sigma_n = zero
            sigma_t = zero
            k_norm = law.k_n
            active = int(0)
            sliding = int(0)
            bond = cand_bond[slot]
            intact = int(0)
            if wp.static(bonded):
                if bond >= 0:
                    intact = 1
                    lc = bonds_lc[bond]
                    # gaps are measured from the bond's reference gap: a freshly bonded grain
                    # starts exactly stress-free
                    g = gap - bonds_gap0[bond]
                    if g > zero:
                        k_norm = law.k_bond
                    sigma_n = -k_norm * g
                    # The tangential gap of a bond is total, not incremental: how far the node's
                    # projection has moved along the bond's own segment since the bond was made.
                    # A function of the two poses, it derives from a potential (the incremental
                    # sum of relative velocities in a turning frame does not, and an undamped
                    # vibrating grain crept up in energy with it).
                    delta_t = cand_xi[slot] - bonds_xi0[bond]
                    sigma_t = law.k_t * delta_t
                    if -sigma_n > law.t_pass:
                        intact = 0
                        log_break(log, bond, int(BreakMode.TENSION), info.step_index[0], info.status)
                    elif wp.abs(sigma_t) > law.c_pass + law.mu * wp.max(sigma_n, zero):
                        intact = 0
                        log_break(log, bond, int(BreakMode.SHEAR), info.step_index[0], info.status)
                    if intact == 0:
                        bonds_intact[bond] = 0
                        bond = -1
                    else:
                        active = 1
            if intact == 0:
                k_norm = law.k_n
                lc = lc_free
                sigma_n, sigma_t, delta_t, active, sliding = free_stress(gap, delta_t, law)
            fn = lc * sigma_n
            ft = lc * sigma_t
            if active != 0:
                fn, ft = damped_forces(sigma_n, sigma_t, lc, vn, vt, m_eff, k_norm, sliding, 1 - intact, law)
                wp.atomic_min(info.min_gap, 0, gap)
                if gap < -law.overlap_limit:
                    # far beyond what the law allows: the next steps may tunnel through
                    flag = int(Status.DEEP_PENETRATION)
                    if (wp.atomic_or(info.status, 0, flag) & flag) == 0:
                        info.status[StatusEntry.BAD_BODY] = a
                        info.status[StatusEntry.BAD_STEP] = info.step_index[0]
            history_tangential[slot] = delta_t
            history_bond[slot] = bond
            history_fn[slot] = fn
            history_ft[slot] = ft
            history_lc[slot] = lc
            history_gap[slot] = gap
            if active != 0:
                scatter_pair_force(body_f, a, b, fn * n - ft * tang, arm_ca, arm_b)

    return contact_law


def launch(model, state, dt: float, record: bool = False) -> list:
    """Evaluate the law on every node's candidates and add the pair forces (one launch)."""
    kern = build(model.precision, model.bonded)
    c = state.contacts
    inputs = [model.data.contour, model.data.bodies, state.bonds_data(), model.data.law, model.types.scalar(dt),
              state.body_data(), state.frames_data(), c.candidates_data(), c.slots_data(), state.log_data(),
              state.info_data()]
    cmd = wp.launch(kern, dim=model.n_nodes, inputs=inputs, device=model.device, record_cmd=record)
    return [cmd] if record else []
