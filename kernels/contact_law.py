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

from .types import (
    BREAK_SHEAR,
    BREAK_TENSION,
    STATUS_BAD_BODY,
    STATUS_BAD_STEP,
    STATUS_DEEP_PENETRATION,
    STATUS_EVENT_OVERFLOW,
    types_for,
)


@functools.cache
def build(precision: str, bonded: bool):
    T = types_for(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.func
    def sees(c_partner: wp.array(dtype=wp.int32), node: int, slots: int, b: int):
        """1 when ``node`` has body b among this step's contact candidates (within detection)."""
        found = int(0)
        for k in range(slots):
            if c_partner[node * slots + k] == b:
                found = 1
        return found

    @wp.func
    def log_break(
        bond: int,
        mode: int,
        step_index: wp.array(dtype=wp.int32),
        event_count: wp.array(dtype=wp.int32),
        event_bond: wp.array(dtype=wp.int32),
        event_step: wp.array(dtype=wp.int32),
        event_mode: wp.array(dtype=wp.int32),
        status: wp.array(dtype=wp.int32),
    ):
        ev = wp.atomic_add(event_count, 0, 1)
        if ev < event_bond.shape[0]:
            event_bond[ev] = bond
            event_step[ev] = step_index[0]
            event_mode[ev] = mode
        else:
            wp.atomic_or(status, 0, STATUS_EVENT_OVERFLOW)

    @wp.kernel(module="unique")
    def contact_law(
        # Model:
        node_body: wp.array(dtype=wp.int32),
        node_prev: wp.array(dtype=wp.int32),
        node_next: wp.array(dtype=wp.int32),
        seg_length: wp.array(dtype=scalar),
        body_inv_mass: wp.array(dtype=scalar),
        bond_gap0: wp.array(dtype=scalar),
        bond_lc: wp.array(dtype=scalar),
        bond_xi0: wp.array(dtype=scalar),
        slots: int,
        k_n: scalar,
        k_t: scalar,
        mu: scalar,
        gamma: scalar,
        k_bond: scalar,
        t_pass: scalar,
        c_pass: scalar,
        overlap_limit: scalar,
        dt: scalar,
        # State in:
        body_qd: wp.array(dtype=vec3),
        node_offset: wp.array(dtype=vec2),
        c_partner: wp.array(dtype=wp.int32),
        c_gap: wp.array(dtype=scalar),
        c_normal: wp.array(dtype=vec2),
        c_arm_b: wp.array(dtype=vec2),
        c_xi: wp.array(dtype=scalar),
        c_tangential: wp.array(dtype=scalar),
        c_lc: wp.array(dtype=scalar),
        c_bond: wp.array(dtype=wp.int32),
        step_index: wp.array(dtype=wp.int32),
        # State out:
        slot_partner: wp.array(dtype=wp.int32),
        slot_tangential: wp.array(dtype=scalar),
        slot_bond: wp.array(dtype=wp.int32),
        slot_fn: wp.array(dtype=scalar),
        slot_ft: wp.array(dtype=scalar),
        slot_lc: wp.array(dtype=scalar),
        slot_gap: wp.array(dtype=scalar),
        body_f: wp.array(dtype=vec3),
        bond_intact: wp.array(dtype=wp.int32),
        event_count: wp.array(dtype=wp.int32),
        event_bond: wp.array(dtype=wp.int32),
        event_step: wp.array(dtype=wp.int32),
        event_mode: wp.array(dtype=wp.int32),
        status: wp.array(dtype=wp.int32),
        min_gap: wp.array(dtype=scalar),
    ):
        i = wp.tid()
        a = node_body[i]
        ip = node_prev[i]
        inx = node_next[i]
        len_prev = seg_length[ip]
        len_next = seg_length[i]
        arm_a = node_offset[i]
        qda = body_qd[a]
        zero = scalar(0.0)
        for k in range(slots):
            sl = i * slots + k
            b = c_partner[sl]
            slot_partner[sl] = b
            if b < 0:
                slot_bond[sl] = -1
                slot_tangential[sl] = zero
                slot_fn[sl] = zero
                slot_ft[sl] = zero
                slot_lc[sl] = zero
                slot_gap[sl] = zero
                continue
            # Contact length of a free contact: the halves of P's segments that face the partner
            # (a neighbour node that sees the same partner marks its segment as facing; none or
            # both: both halves, a corner poking into a face). That rule depends on other nodes,
            # so it is applied only while the contact carries no force: a loaded contact keeps the
            # length it had (carried in c_lc), and its elastic force stays the gradient of
            # k lc g^2 / 2 for its whole life. An intact bond uses the length fixed when it was made.
            lc_free = c_lc[sl]
            if lc_free <= zero:
                f_prev = sees(c_partner, ip, slots, b)
                f_next = sees(c_partner, inx, slots, b)
                lc_free = scalar(0.5) * (len_prev + len_next)
                if f_prev + f_next == 1:
                    lc_free = scalar(0.5) * (scalar(f_prev) * len_prev + scalar(f_next) * len_next)
            lc = lc_free
            gap = c_gap[sl]
            n = c_normal[sl]
            tang = vec2(-n[1], n[0])
            # One contact point C, midway between P and its projection on B: velocities are
            # compared and the force pair is applied there, so a rigid co-rotation of A and B
            # loads no spring and the pair exerts no net torque (angular momentum is conserved).
            half = scalar(0.5) * gap * n
            arm_ca = arm_a - half
            arm_b = c_arm_b[sl] + half
            va = vec2(qda[0] - qda[2] * arm_ca[1], qda[1] + qda[2] * arm_ca[0])
            qdb = body_qd[b]
            vb = vec2(qdb[0] - qdb[2] * arm_b[1], qdb[1] + qdb[2] * arm_b[0])
            vrel = va - vb
            vn = wp.dot(vrel, n)
            vt = wp.dot(vrel, tang)
            delta_t = c_tangential[sl] + vt * dt
            m_eff = scalar(1.0) / (body_inv_mass[a] + body_inv_mass[b])
            sigma_n = zero
            sigma_t = zero
            k_norm = k_n
            active = int(0)
            sliding = int(0)
            bond = c_bond[sl]
            intact = int(0)
            if wp.static(bonded):
                if bond >= 0:
                    intact = 1
                    lc = bond_lc[bond]
                    # gaps are measured from the bond's reference gap: a freshly bonded grain
                    # starts exactly stress-free
                    g = gap - bond_gap0[bond]
                    if g > zero:
                        k_norm = k_bond
                    sigma_n = -k_norm * g
                    # The tangential gap of a bond is total, not incremental: how far the node's
                    # projection has moved along the bond's own segment since the bond was made.
                    # A function of the two poses, it derives from a potential (the incremental
                    # sum of relative velocities in a turning frame does not, and an undamped
                    # vibrating grain crept up in energy with it).
                    delta_t = c_xi[sl] - bond_xi0[bond]
                    sigma_t = k_t * delta_t
                    if -sigma_n > t_pass:
                        intact = 0
                        log_break(bond, BREAK_TENSION, step_index, event_count, event_bond, event_step, event_mode, status)
                    elif wp.abs(sigma_t) > c_pass + mu * wp.max(sigma_n, zero):
                        intact = 0
                        log_break(bond, BREAK_SHEAR, step_index, event_count, event_bond, event_step, event_mode, status)
                    if intact == 0:
                        bond_intact[bond] = 0
                        bond = -1
                    else:
                        active = 1
            if intact == 0:
                k_norm = k_n
                lc = lc_free
                if gap < zero:
                    active = 1
                    sigma_n = -k_n * gap
                    sigma_t = k_t * delta_t
                    cap = mu * sigma_n
                    if wp.abs(sigma_t) > cap:
                        sigma_t = wp.sign(sigma_t) * cap
                        delta_t = sigma_t / k_t
                        sliding = 1
                else:
                    sigma_n = zero
                    sigma_t = zero
                    delta_t = zero
            fn = lc * sigma_n
            ft = lc * sigma_t
            if active != 0:
                cn = scalar(2.0) * gamma * wp.sqrt(m_eff * k_norm * lc)
                fn = fn - cn * vn
                if sliding == 0:
                    ct = scalar(2.0) * gamma * wp.sqrt(m_eff * k_t * lc)
                    ft = ft + ct * vt
                if intact == 0:
                    # A free contact neither glues (its damper must not pull a separating pair
                    # together) nor exceeds Coulomb with its damper: the elastic history is kept
                    # as the spring-only rule left it.
                    fn = wp.max(fn, zero)
                    ft = wp.clamp(ft, -mu * fn, mu * fn)
                wp.atomic_min(min_gap, 0, gap)
                if gap < -overlap_limit:
                    # far beyond what the law allows: the next steps may tunnel through
                    if (wp.atomic_or(status, 0, STATUS_DEEP_PENETRATION) & STATUS_DEEP_PENETRATION) == 0:
                        status[STATUS_BAD_BODY] = a
                        status[STATUS_BAD_STEP] = step_index[0]
            slot_tangential[sl] = delta_t
            slot_bond[sl] = bond
            slot_fn[sl] = fn
            slot_ft[sl] = ft
            slot_lc[sl] = lc
            slot_gap[sl] = gap
            if active != 0:
                force = fn * n - ft * tang
                wp.atomic_add(body_f, a, vec3(force[0], force[1], arm_ca[0] * force[1] - arm_ca[1] * force[0]))
                wp.atomic_add(body_f, b, vec3(-force[0], -force[1], -(arm_b[0] * force[1] - arm_b[1] * force[0])))

    return contact_law
