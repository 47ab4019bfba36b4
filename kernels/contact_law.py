"""Contact law: free Coulomb contacts and, when the model has bonds, Bonded Mohr-Coulomb.

One thread per node walks its contact slots (one per partner body) and:
- takes the contact length L_c: for an intact bond the length fixed when the bond was made
  (the halves of P's segments that faced that partner at t = 0, Model.bond_lc); for a free
  contact the halves that face the partner, decided only while the contact carries no force
  and kept while it is loaded. Neither switches under load, so the elastic forces derive from a
  potential;
- for a free contact whose length leaves one half of P's segments out (a face's end node), adds
  the penalty of that half's penetrating part, a wedge: the half P-M (M the segment's
  midpoint) is taken as straight and its penetration integrated, W = l int_0^1/2 max(0, d(s))^2
  ds with d linear from P's overlap to the neighbour Q's (the neighbour's gap against P's
  partner line, never deeper than P's), energy k_n W / 2; its gradient is a force at P and one
  at Q. It is O(d^3 / l) for a steep side (nothing) and grows to the half's full length when
  the side lies on the partner: a blunt corner whose short edge is the "face" is resisted by its
  long sides too (see docs/model.md);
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

from .data import log_break, structs_for, waits
from .narrowphase import candidates_struct
from .types import KERNEL_OPTIONS, BreakMode, Status, StatusEntry, types_for


@functools.cache
def law_struct(precision: str):
    scalar = types_for(precision).scalar

    @wp.struct
    class LawConstants:
        """Per-pass constants of the law (laws.ContactLaw.kernel_constants), SI."""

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
def corner_wedge_func(precision: str):
    """The corner-min wedge's integral and gradient coefficients (a wp.func of this precision),
    for the law kernel and for its unit test."""
    scalar = types_for(precision).scalar
    vec4 = wp.types.vector(length=4, dtype=scalar)

    @wp.func
    def corner_wedge_terms(c: vec4, m: vec4, count: int, cap_line: int):
        """The corner-min wedge (ContactOptions.corner_wedge; docs/model.md): d(s) = min over the
        cap (slot 0: c[0], m[0] = 0, P's shallowest depth) and the lines 1..count of c_i + m_i s
        (c_i P's depth below line i, c_i + m_i Q's), integrated over the half s in [0, 1/2].
        Each function is the min on one interval (the min of linear functions is concave), found
        directly; ties go to the lower index. Returns (a_p, a_q, u): the force on A at P is
        sum_i a_p[i] n_i, at Q sum_i a_q[i] n_i (times k_n/2 and the half's segment length, as
        wedge_forces), and u = int max(0, d)^2 ds."""
        zero = scalar(0.0)
        a_p = vec4(zero, zero, zero, zero)
        a_q = vec4(zero, zero, zero, zero)
        u = zero
        for k in range(4):
            if k <= count:
                lo = zero
                hi = scalar(0.5)
                ok = int(1)
                for j in range(4):
                    if j <= count and j != k:
                        dm = m[k] - m[j]
                        dc = c[j] - c[k]
                        if dm > zero:
                            hi = wp.min(hi, dc / dm)
                        elif dm < zero:
                            lo = wp.max(lo, dc / dm)
                        elif dc < zero or (dc == zero and j < k):
                            ok = 0
                if m[k] > zero:
                    lo = wp.max(lo, -c[k] / m[k])
                elif m[k] < zero:
                    hi = wp.min(hi, -c[k] / m[k])
                elif c[k] <= zero:
                    ok = 0
                if ok != 0 and hi > lo:
                    h1 = hi - lo
                    h2 = hi * hi - lo * lo
                    h3 = hi * hi * hi - lo * lo * lo
                    j0 = c[k] * h1 + m[k] * h2 / scalar(2.0)
                    j1 = c[k] * h2 / scalar(2.0) + m[k] * h3 / scalar(3.0)
                    u = u + c[k] * c[k] * h1 + c[k] * m[k] * h2 + m[k] * m[k] * h3 / scalar(3.0)
                    if k == 0:
                        a_p[cap_line] = a_p[cap_line] + scalar(2.0) * j0
                    else:
                        a_p[k] = a_p[k] + scalar(2.0) * (j0 - j1)
                        a_q[k] = a_q[k] + scalar(2.0) * j1
        return a_p, a_q, u
    return corner_wedge_terms


@functools.cache
def build(precision: str, bonded: bool, batched: bool = False, slots: int = 4, scatter: bool = True,
          corner: bool = False):
    """The law kernel of one variant; ``slots`` (contact slots per node) is compiled in, so the
    loops over a node's slots unroll (see narrowphase.build)."""
    SLOTS = int(slots)
    T = types_for(precision)
    S = structs_for(precision)
    Candidates = candidates_struct(precision)
    LawConstants = law_struct(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    # (The hot helpers take arrays, not structs: a wp.func receives its arguments by value, and
    # a struct of ten arrays copied for every slot cost the law a fifth of its time on the CPU.)
    @wp.func
    def sees(cand_partner: wp.array(dtype=wp.int32), node: int, b: int):
        """1 when ``node`` has body b among this step's contact candidates (within detection)."""
        found = int(0)
        for k in range(wp.static(SLOTS)):
            if cand_partner[node * wp.static(SLOTS) + k] == b:
                found = 1
        return found

    @wp.func
    def free_contact_length(carried_lc: scalar, carried_wedge: int, cand_partner: wp.array(dtype=wp.int32),
                            node_prev: int, node_next: int, len_prev: scalar, len_next: scalar, b: int):
        """Contact length of a free contact, m, and the half it leaves out (1 previous, 2 next,
        0 none): the halves of P's segments that face the partner (a neighbour node that sees
        the same partner marks its segment as facing; none or both: both halves, a corner
        poking into a face). That rule depends on other nodes, so it is applied only while the
        contact carries no force: a loaded contact keeps the length and the wedge half it had,
        and its elastic force stays the gradient of one potential for its whole life."""
        lc_free = carried_lc
        wedge = carried_wedge
        if lc_free <= scalar(0.0):
            f_prev = sees(cand_partner, node_prev, b)
            f_next = sees(cand_partner, node_next, b)
            lc_free = scalar(0.5) * (len_prev + len_next)
            wedge = 0
            if f_prev + f_next == 1:
                lc_free = scalar(0.5) * (scalar(f_prev) * len_prev + scalar(f_next) * len_next)
                wedge = 1 + f_prev  # the half towards the neighbour that does not see the partner
        return lc_free, wedge

    @wp.func
    def wedge_forces(d0: scalar, rise: scalar, run: scalar, xi_p: scalar, len_b: scalar, len_q: scalar,
                     half_k: scalar):
        """The wedge penalty of the half P-M of the segment P-Q that a free contact's length
        leaves out, and its exact gradient. In the partner segment's frame (tangent t along it
        from its first node, normal n out of B) P is at (xi_p, -d0) and Q - P = (run, rise), m;
        the half's overlap is d(s) = d0 - s max(0, rise) (never deeper than at P) for s in
        [0, 1/2], counted where it is positive and where the half is still over the segment
        (0 <= xi_p + s run <= len_b). U = half_k len_q int d(s)^2 ds, half_k = k_n / 2 (Pa/m).
        Returns the normal and tangential forces on A at P and at Q (N/m, along +n and +t);
        B takes the opposite ones at the same points, so U is the potential of the pair. Zero
        while P does not overlap."""
        zero = scalar(0.0)
        one = scalar(1.0)
        fp_n = zero
        fp_t = zero
        fq_n = zero
        fq_t = zero
        if d0 > zero and len_q > zero:
            drop = wp.max(rise, zero)
            s = scalar(0.5)
            if drop > zero:
                s = wp.min(s, d0 / drop)  # where the side leaves B's surface
            spans = int(0)
            s_span = s
            if run > zero:
                s_span = (len_b - xi_p) / run
            elif run < zero:
                s_span = -xi_p / run
            if s_span < s:  # the half passes B's end first (P at or beyond it: nothing is over B)
                s = zero
                if s_span > zero:
                    s = s_span
                    spans = 1
            s2 = s * s
            dw_d0 = len_q * (d0 * (scalar(2.0) * s - s2) - drop * (s2 - scalar(2.0) / scalar(3.0) * s2 * s))
            dw_dq = zero
            if rise > zero:
                dw_dq = len_q * (d0 * s2 - scalar(2.0) / scalar(3.0) * drop * s2 * s)
            else:  # the half at P's depth: U does not depend on Q's depth
                dw_d0 = len_q * d0 * scalar(2.0) * s
            dw_xp = zero
            dw_xq = zero
            if spans != 0:
                d_end = d0 - s * drop
                edge = len_q * d_end * d_end / run
                dw_xp = edge * (s - one)
                dw_xq = -edge * s
            fp_n = half_k * dw_d0
            fq_n = half_k * dw_dq
            fp_t = -half_k * dw_xp
            fq_t = -half_k * dw_xq
        return fp_n, fp_t, fq_n, fq_t

    vec4 = wp.types.vector(length=4, dtype=scalar)
    corner_wedge_terms = corner_wedge_func(precision)

    @wp.func
    def convex_neighbour_line(e_first: vec2, e_second: vec2, len_first: scalar, len_second: scalar,
                              neighbour: int, x_line: vec2, p_b: vec2, q_b: vec2, n_default: vec2, big: scalar):
        """For the corner wedge: where two consecutive segments of B (edges e_first then e_second)
        meet at a convex corner, the outward normal of the neighbour's line (``neighbour`` 2: the
        second edge, after the candidate's segment; 1: the first, before it; through x_line, m
        from B's centroid) and P's and Q's depths below it as (c, m): c at P, c + m at Q. Any
        other corner (concave, collinear, a zero-length seam edge) gives a line that is never
        the min (c = big)."""
        zero = scalar(0.0)
        normal = n_default
        c = big
        m = zero
        if len_first > zero and len_second > zero:
            turn = e_first[0] * e_second[1] - e_first[1] * e_second[0]
            if turn > zero and not (wp.dot(e_first, e_second) > zero and turn <= scalar(1e-9) * len_first * len_second):
                if neighbour == 2:
                    normal = vec2(e_second[1], -e_second[0]) / len_second
                else:
                    normal = vec2(e_first[1], -e_first[0]) / len_first
                c = wp.dot(x_line - p_b, normal)
                m = wp.dot(x_line - q_b, normal) - c
        return normal, c, m

    @wp.func
    def point_velocity(qd: vec3, arm: vec2):
        """Velocity of the body point at ``arm`` from the centroid, m/s."""
        return vec2(qd[0] - qd[2] * arm[1], qd[1] + qd[2] * arm[0])

    @wp.func
    def free_stress(gap: scalar, delta_t: scalar, sigma_wedge: scalar, law: LawConstants):
        """Coulomb contact: (sigma_n, sigma_t, elastic tangential gap, active, sliding), Pa and m.
        sigma_wedge (Pa) is the wedge's normal force over L_c: the Coulomb cap counts it."""
        zero = scalar(0.0)
        sigma_n = zero
        sigma_t = zero
        active = int(0)
        sliding = int(0)
        if gap < zero:
            active = 1
            sigma_n = -law.k_n * gap
            sigma_t = law.k_t * delta_t
            cap = law.mu * (sigma_n + sigma_wedge)
            if wp.abs(sigma_t) > cap:
                sigma_t = wp.sign(sigma_t) * cap
                delta_t = sigma_t / law.k_t
                sliding = 1
        else:
            delta_t = zero
        return sigma_n, sigma_t, delta_t, active, sliding

    @wp.func
    def damped_forces(sigma_n: scalar, sigma_t: scalar, lc: scalar, vn: scalar, vt: scalar, m_eff: scalar,
                      k_norm: scalar, sliding: int, free: int, f_wedge: scalar, law: LawConstants):
        """Normal and tangential force (N/m) of an active contact: the springs times L_c plus
        the viscous dampers. A free contact neither glues (its damper must not pull a separating
        pair together) nor exceeds Coulomb with its damper (f_wedge, the wedge's normal force,
        N/m, counts in the cap); the elastic history is kept as the spring-only rule left it."""
        fn = lc * sigma_n
        ft = lc * sigma_t
        cn = scalar(2.0) * law.gamma * wp.sqrt(m_eff * k_norm * lc)
        fn = fn - cn * vn
        if sliding == 0:
            ct = scalar(2.0) * law.gamma * wp.sqrt(m_eff * law.k_t * lc)
            ft = ft + ct * vt
        if free != 0:
            fn = wp.max(fn, scalar(0.0))
            ft = wp.clamp(ft, -law.mu * (fn + f_wedge), law.mu * (fn + f_wedge))
        return fn, ft

    @wp.func
    def scatter_pair_force(body_f: wp.array(dtype=vec3), a: int, b: int, force: vec2, arm_a: vec2, arm_b: vec2):
        """The force on A at arm_a and the opposite one on B at arm_b (both from the common
        contact point), with their torques."""
        wp.atomic_add(body_f, a, vec3(force[0], force[1], arm_a[0] * force[1] - arm_a[1] * force[0]))
        wp.atomic_add(body_f, b, vec3(-force[0], -force[1], -(arm_b[0] * force[1] - arm_b[1] * force[0])))

    @wp.kernel(**KERNEL_OPTIONS)
    def contact_law(
        contour: S.Contour,
        bodies: S.Bodies,
        bonds: S.Bonds,
        laws: wp.array(dtype=LawConstants),
        dts: wp.array(dtype=scalar),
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
        history_wedge = history.wedge
        cand_wedge = cand.wedge
        cand_segment = cand.segment
        seg_length = contour.seg_length
        frames_offset = frames.offset
        body_qd = body.qd
        body_f = body.f
        bonds_lc = bonds.lc
        bonds_gap0 = bonds.gap0
        bonds_xi0 = bonds.xi0
        bonds_wedge = bonds.wedge
        bonds_intact = bonds.intact
        bodies_inv_mass = bodies.inv_mass
        # A node that found nothing and had nothing has no work (every empty slot already holds
        # the reset values, see below): most nodes of a loose packing. Decided before the
        # per-node loads, which were a fifth of the law's cost there.
        busy = int(0)
        for k in range(wp.static(SLOTS)):
            if cand_partner[i * wp.static(SLOTS) + k] >= 0 or history_partner[i * wp.static(SLOTS) + k] >= 0:
                busy = 1
        if busy == 0:
            return
        a = contour.node_body[i]
        w = bodies.world[a]  # the node's world: its constants and its time step
        if wp.static(batched):
            if waits(info, w):
                return
        law = laws[w]
        dt = dts[w]
        ip = contour.node_prev[i]
        inx = contour.node_next[i]
        len_prev = seg_length[ip]
        len_next = seg_length[i]
        arm_a = frames_offset[i]
        qda = body_qd[a]
        zero = scalar(0.0)
        for k in range(wp.static(SLOTS)):
            slot = i * wp.static(SLOTS) + k
            b = cand_partner[slot]
            if b < 0:  # an empty slot
                # An empty slot (partner -1) always holds these reset values (the initial slots
                # do, and only this loop writes slots), so one that was empty already is left
                # alone: most slots of a loose packing stay empty, and the stores were most of
                # the law's cost there.
                if history_partner[slot] < 0:
                    continue
                history_partner[slot] = -1
                history_bond[slot] = -1
                history_tangential[slot] = zero
                history_fn[slot] = zero
                history_ft[slot] = zero
                history_lc[slot] = zero
                history_gap[slot] = zero
                history_wedge[slot] = 0
                continue
            history_partner[slot] = b
            lc = zero
            wedge = int(0)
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
            broke_loaded = int(0)  # the bond broke in this step while its contact was loaded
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
                        log_break(log, bond, int(BreakMode.TENSION), info.step_index[w], info.status)
                    elif wp.abs(sigma_t) > law.c_pass + law.mu * wp.max(sigma_n, zero):
                        intact = 0
                        log_break(log, bond, int(BreakMode.SHEAR), info.step_index[w], info.status)
                    if intact == 0:
                        bonds_intact[bond] = 0
                        bond = -1
                        # the free contact it leaves keeps the bond's length while loaded, and
                        # the half that length leaves out becomes its wedge (below)
                        if cand_lc[slot] > zero:
                            broke_loaded = 1
                    else:
                        active = 1
            fw_pn = zero  # the wedge's forces at P and at Q (normal, tangential), N/m
            fw_pt = zero
            fw_qn = zero
            fw_qt = zero
            node_q = int(-1)
            if intact == 0:
                # (Only a free contact needs its length rule, which reads the neighbours'
                # candidates: an intact bond's length is its own, and most slots of a bonded
                # scene are bonds.)
                lc, wedge = free_contact_length(cand_lc[slot], cand_wedge[slot], cand_partner, ip, inx, len_prev,
                                                len_next, b)
                if broke_loaded != 0:
                    wedge = bonds_wedge[cand_bond[slot]]
                k_norm = law.k_n
                if wedge != 0 and gap < zero:
                    node_q = ip
                    len_q = len_prev
                    if wedge == 2:
                        node_q = inx
                        len_q = len_next
                    pq = frames_offset[node_q] - arm_a  # P and Q are on the same rigid body
                    # The partner's surface goes on past the segment's ends where its
                    # neighbouring segment is collinear (a wall's or a face's subdivision) or
                    # turns toward A (a concave corner: B goes on there, and the vertex candidate
                    # of the narrowphase reports either side at that corner): the wedge is clipped
                    # only at a convex corner, not at every node of B (clipped at a node, a
                    # corner's wedge went from nothing to all as its projection crossed it: a
                    # force jump at the same gap, docs/model.md "Jumps at a partner's corner")
                    sb = cand_segment[slot]
                    len_b = seg_length[sb]
                    xi_b = cand_xi[slot]
                    s_next = contour.node_next[sb]
                    e_b = frames_offset[s_next] - frames_offset[sb]
                    e_n = frames_offset[contour.node_next[s_next]] - frames_offset[s_next]
                    if seg_length[s_next] > zero:
                        turn_n = e_b[0] * e_n[1] - e_b[1] * e_n[0]
                        if turn_n < zero or (wp.dot(e_b, e_n) > zero
                                             and wp.abs(turn_n) <= scalar(1e-9) * len_b * seg_length[s_next]):
                            len_b = len_b + seg_length[s_next]
                    s_prev = contour.node_prev[sb]
                    e_p = frames_offset[sb] - frames_offset[s_prev]
                    if seg_length[s_prev] > zero:
                        turn_p = e_p[0] * e_b[1] - e_p[1] * e_b[0]
                        if turn_p < zero or (wp.dot(e_b, e_p) > zero
                                             and wp.abs(turn_p) <= scalar(1e-9) * len_b * seg_length[s_prev]):
                            len_b = len_b + seg_length[s_prev]
                            xi_b = xi_b + seg_length[s_prev]
                    if wp.static(corner):
                        # (ContactOptions.corner_wedge) The half's depth is the min over the
                        # segment's line and the lines of its neighbours across convex ends, so it
                        # is the same whichever side of a convex corner P projects on: no jump
                        # where P crosses the corner's bisector (docs/model.md). A concave
                        # vertex's candidate (its normal along V - P) keeps the one-line rule.
                        n_seg = vec2(e_b[1], -e_b[0]) / seg_length[sb]
                        if wp.dot(n_seg, n) > scalar(1.0) - scalar(1e-9):
                            big = scalar(1e30)  # (a line that is never the min)
                            p_b = cand_arm_b[slot] + gap * n  # P and Q from B's centroid
                            q_b = p_b + pq
                            cw = vec4(zero, wp.dot(frames_offset[sb] - p_b, n), big, big)
                            mw = vec4(zero, wp.dot(frames_offset[sb] - q_b, n) - cw[1], zero, zero)
                            # (the next side follows sb, the previous side precedes it)
                            n_next, c_next, m_next = convex_neighbour_line(e_b, e_n, seg_length[sb],
                                                                           seg_length[s_next], 2, frames_offset[s_next],
                                                                           p_b, q_b, n, big)
                            n_prev, c_prev, m_prev = convex_neighbour_line(e_p, e_b, seg_length[s_prev],
                                                                           seg_length[sb], 1, frames_offset[s_prev],
                                                                           p_b, q_b, n, big)
                            cw[2] = c_next
                            mw[2] = m_next
                            cw[3] = c_prev
                            mw[3] = m_prev
                            cap_line = int(1)
                            if cw[2] < cw[cap_line]:
                                cap_line = 2
                            if cw[3] < cw[cap_line]:
                                cap_line = 3
                            cw[0] = cw[cap_line]
                            a_p, a_q, u_w = corner_wedge_terms(cw, mw, 3, cap_line)  # (u_w: for the tests)
                            hk = scalar(0.5) * law.k_n * len_q
                            f_p = hk * (a_p[1] * n + a_p[2] * n_next + a_p[3] * n_prev)
                            f_q = hk * (a_q[1] * n + a_q[2] * n_next + a_q[3] * n_prev)
                            fw_pn = wp.dot(f_p, n)
                            fw_pt = wp.dot(f_p, tang)
                            fw_qn = wp.dot(f_q, n)
                            fw_qt = wp.dot(f_q, tang)
                        else:  # (a concave vertex's candidate: the rule below)
                            fw_pn, fw_pt, fw_qn, fw_qt = wedge_forces(-gap, wp.dot(pq, n), wp.dot(pq, tang), xi_b,
                                                                      len_b, len_q, scalar(0.5) * law.k_n)
                    else:
                        fw_pn, fw_pt, fw_qn, fw_qt = wedge_forces(-gap, wp.dot(pq, n), wp.dot(pq, tang), xi_b,
                                                                  len_b, len_q, scalar(0.5) * law.k_n)
                sigma_w = zero  # the wedge's normal force per unit L_c, for the Coulomb cap
                if lc > zero:  # (a zero length: a node between inactive seam edges of a wall)
                    sigma_w = (fw_pn + fw_qn) / lc
                sigma_n, sigma_t, delta_t, active, sliding = free_stress(gap, delta_t, sigma_w, law)
            else:
                wedge = 0
            fn = lc * sigma_n
            ft = lc * sigma_t
            if active != 0:
                fn, ft = damped_forces(sigma_n, sigma_t, lc, vn, vt, m_eff, k_norm, sliding, 1 - intact,
                                       fw_pn + fw_qn, law)
                wp.atomic_min(info.min_gap, w, gap)
                if gap < -law.overlap_limit:
                    # far beyond what the law allows: the next steps may tunnel through
                    flag = int(Status.DEEP_PENETRATION)
                    if (wp.atomic_or(info.status, 0, flag) & flag) == 0:
                        info.status[StatusEntry.BAD_BODY] = a
                        info.status[StatusEntry.BAD_STEP] = info.step_index[w]
            history_tangential[slot] = delta_t
            history_bond[slot] = bond
            history_fn[slot] = fn + fw_pn + fw_qn  # the contact's whole normal force
            history_ft[slot] = ft
            history_lc[slot] = lc
            history_gap[slot] = gap
            history_wedge[slot] = wedge
            if wp.static(scatter):
                if active != 0:
                    if wp.static(corner):
                        # the wedge's force at P itself (on A, and at the same point on B), not at
                        # the contact point midway to P's projection: the corner wedge's force
                        # is not along n, and moved along n it would carry a torque that no
                        # potential gives, one that turns with n where P crosses the bisector
                        scatter_pair_force(body_f, a, b, fn * n - ft * tang, arm_ca, arm_b)
                        if fw_pn != zero or fw_pt != zero:
                            scatter_pair_force(body_f, a, b, fw_pn * n + fw_pt * tang, arm_a,
                                               cand_arm_b[slot] + gap * n)
                    else:
                        scatter_pair_force(body_f, a, b, (fn + fw_pn) * n - (ft - fw_pt) * tang, arm_ca, arm_b)
                    if fw_qn != zero or fw_qt != zero:  # (most wedges end before Q's side of B)
                        # at Q itself on A, and at the same point on B (its arm from P's projection)
                        arm_q = frames_offset[node_q]
                        scatter_pair_force(body_f, a, b, fw_qn * n + fw_qt * tang, arm_q,
                                           cand_arm_b[slot] + gap * n + arm_q - arm_a)

    return contact_law


def launch(model, state, dt, record: bool = False, scatter: bool = True) -> list:
    """Evaluate the law on every node's candidates and add the pair forces (one launch); dt:
    the time step of each world, s (a device array). ``scatter=False`` compiles the force
    pair's atomics out, for benchmarks/stage_times.py's bound on what removing them could save
    (#14's per-body gather lever): its forces are wrong, never step a run with it."""
    kern = build(model.precision, model.bonded, model.n_worlds > 1, model.slots, scatter,
                 getattr(model, "corner_wedge", False))
    c = state.contacts
    inputs = [model.data.contour, model.data.bodies, state.bonds_data(), model.data.laws, dt,
              state.body_data(), state.frames_data(), c.candidates_data(), c.slots_data(), state.log_data(),
              state.info_data()]
    cmd = wp.launch(kern, dim=model.n_nodes, inputs=inputs, device=model.device, record_cmd=record)
    return [cmd] if record else []
