"""Narrowphase: two-pass node-to-segment contact detection with per-node contact slots.

Each node P of body A looks at the segments listed in its grid cell. For a segment S of another
body B it projects P on S; the candidate is kept when the projection falls on S, the signed gap
lies in [-penetration_limit, detection], and S faces P (S's outward normal points against P's
vertex normal: without this a node at a corner would also "touch" the partner's side that runs
through the same point, with zero gap). Per partner body the candidate with the smallest |gap|
wins (a tiny tie-break on facing decides exact ties, which happen at shared vertices of a
freshly tessellated grain). Both passes come from the same kernel: B's nodes look at A's
segments in their own threads.

History (tangential gap, bond id) lives in fixed slots per node keyed by the partner body, so it
survives when P slides from one segment of B onto the next. A node thread owns its slots: no
sort and no atomics are needed to find last step's contact. An intact bond whose contact is not
found any more is broken (mode LOST) and logged.
"""


import functools

import warp as wp

from .types import (
    BREAK_LOST,
    STATUS_EVENT_OVERFLOW,
    STATUS_NEEDED_SLOTS,
    STATUS_SLOT_OVERFLOW,
    clamp_cell,
    types_for,
    wrap_cell,
)


PROJECTION_TOLERANCE = 1e-6  # relative to the segment length
BONDED_PROJECTION_TOLERANCE = 0.5  # for partners the node is bonded to (see the loop)


@functools.cache
def build(precision: str, periodic: bool):
    T = types_for(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3

    @wp.kernel(module="unique")
    def narrowphase(
        # Model:
        node_body: wp.array(dtype=wp.int32),
        node_next: wp.array(dtype=wp.int32),
        body_kinematic: wp.array(dtype=wp.int32),
        bond_segment: wp.array(dtype=wp.int32),
        grid_origin: vec2,
        inv_cell: scalar,
        nx: int,
        ny: int,
        cell_capacity: int,
        slots: int,
        detection: scalar,
        penetration_limit: scalar,
        new_contact_limit: scalar,
        tie_eps: scalar,
        period: scalar,
        # State in:
        body_q: wp.array(dtype=vec3),
        node_offset: wp.array(dtype=vec2),
        node_normal: wp.array(dtype=vec2),
        cell_count: wp.array(dtype=wp.int32),
        cell_items: wp.array(dtype=wp.int32),
        slot_partner: wp.array(dtype=wp.int32),
        slot_tangential: wp.array(dtype=scalar),
        slot_bond: wp.array(dtype=wp.int32),
        slot_gap: wp.array(dtype=scalar),
        slot_lc: wp.array(dtype=scalar),
        step_index: wp.array(dtype=wp.int32),
        # State out (per-step contact candidates, bond flags, log, status):
        c_partner: wp.array(dtype=wp.int32),
        c_segment: wp.array(dtype=wp.int32),
        c_gap: wp.array(dtype=scalar),
        c_normal: wp.array(dtype=vec2),
        c_arm_b: wp.array(dtype=vec2),
        c_xi: wp.array(dtype=scalar),
        c_tangential: wp.array(dtype=scalar),
        c_lc: wp.array(dtype=scalar),
        c_bond: wp.array(dtype=wp.int32),
        c_score: wp.array(dtype=scalar),
        bond_intact: wp.array(dtype=wp.int32),
        event_count: wp.array(dtype=wp.int32),
        event_bond: wp.array(dtype=wp.int32),
        event_step: wp.array(dtype=wp.int32),
        event_mode: wp.array(dtype=wp.int32),
        rebuild_flag: wp.array(dtype=wp.int32),
        status: wp.array(dtype=wp.int32),
    ):
        i = wp.tid()
        if i == 0:
            rebuild_flag[0] = 0  # the grid kernels of this step have all run
        base = i * slots
        for k in range(slots):
            c_partner[base + k] = -1
        a = node_body[i]
        kin_a = body_kinematic[a]
        qa = body_q[a]
        ca = vec2(qa[0], qa[1])
        arm_a = node_offset[i]
        nv = node_normal[i]
        p = ca + arm_a - grid_origin
        ix = int(wp.floor(p[0] * inv_cell))
        if wp.static(periodic):
            ix = wrap_cell(ix, nx)
        else:
            ix = clamp_cell(ix, nx)
        iy = clamp_cell(int(wp.floor(p[1] * inv_cell)), ny)
        cell = iy * nx + ix
        n_items = wp.min(cell_count[cell], cell_capacity)
        n_found = int(0)
        overflow = int(0)
        for j in range(n_items):
            s = cell_items[cell * cell_capacity + j]
            b = node_body[s]
            if b == a:
                continue
            if kin_a != 0 and body_kinematic[b] != 0:
                continue
            qb = body_q[b]
            # Relative coordinates first (float64 centroid difference), then the small offsets:
            # gaps of 1e-9 m stay resolved at mm distances from the origin.
            d0 = vec2(qb[0] - qa[0], qb[1] - qa[1]) + node_offset[s] - arm_a
            if wp.static(periodic):
                d0 = vec2(d0[0] - period * wp.round(d0[0] / period), d0[1])
            e = node_offset[node_next[s]] - node_offset[s]
            len2 = wp.dot(e, e)
            t = -wp.dot(d0, e) / len2
            # A node sitting on a vertex of B (shared vertices of a tessellated grain) must not
            # fall between B's two segments through round-off. A node bonded to B sits at the
            # end of B's edge: the first tangential micro-slip would take it off the edge and
            # break the bond for nothing, so bonded partners are projected on the edge's line.
            tol = scalar(PROJECTION_TOLERANCE)
            floor = -new_contact_limit
            own_segment = int(-1)
            for m in range(slots):
                if slot_partner[base + m] == b:
                    floor = wp.max(-penetration_limit, wp.min(slot_gap[base + m], scalar(0.0)) - new_contact_limit)
                    pb = slot_bond[base + m]
                    if pb >= 0:
                        if bond_intact[pb] != 0:
                            own_segment = bond_segment[pb]
            # An intact bond stays on the segment it was made on: at a vertex where three
            # subgrains meet, B's other edge through the same point is nearer in |gap| as soon
            # as the face is loaded, and the bond would jump there (softer, sheared, weaker).
            if own_segment >= 0:
                if s != own_segment:
                    continue
                tol = scalar(BONDED_PROJECTION_TOLERANCE)
            if t < -tol or t > scalar(1.0) + tol:
                continue
            if tol == scalar(PROJECTION_TOLERANCE):
                t = wp.clamp(t, scalar(0.0), scalar(1.0))
            seg_len = wp.sqrt(len2)
            tang = e / seg_len
            nrm = vec2(tang[1], -tang[0])
            gap = -wp.dot(d0, nrm)
            if gap > detection:
                continue
            facing = wp.dot(nrm, nv)
            if facing >= scalar(0.0):
                continue
            # Overlaps change by a tiny amount per step: a contact may deepen slowly, but a new
            # contact, or a known partner's gap jumping deeper, is B's far side seen through A (or
            # through a concave corner, or after P slid off the near segment), never a contact.
            if gap < floor:
                continue
            score = wp.abs(gap) + tie_eps * seg_len * (scalar(1.0) + facing)
            # find this partner's slot, or open one
            slot = int(-1)
            for k in range(n_found):
                if c_partner[base + k] == b:
                    slot = k
            if slot < 0:
                if n_found < slots:
                    slot = n_found
                    n_found = n_found + 1
                    c_partner[base + slot] = b
                    c_score[base + slot] = score + scalar(1.0)
                else:
                    overflow = overflow + 1
            if slot >= 0:
                if score < c_score[base + slot]:
                    c_score[base + slot] = score
                    c_segment[base + slot] = s
                    c_gap[base + slot] = gap
                    c_normal[base + slot] = nrm
                    # the contact point on B, relative to B's centroid
                    c_arm_b[base + slot] = node_offset[s] + t * e
                    # the projection's distance along S from its first node (m): a bond's
                    # tangential gap is its change since the bond was made
                    c_xi[base + slot] = t * seg_len
        if overflow > 0:
            wp.atomic_or(status, 0, STATUS_SLOT_OVERFLOW)
            wp.atomic_max(status, STATUS_NEEDED_SLOTS, n_found + overflow)
        # carry history over from last step's slots of the same partner
        for k in range(n_found):
            c_tangential[base + k] = scalar(0.0)
            c_lc[base + k] = scalar(0.0)
            c_bond[base + k] = -1
            b = c_partner[base + k]
            for m in range(slots):
                if slot_partner[base + m] == b:
                    c_tangential[base + k] = slot_tangential[base + m]
                    if slot_gap[base + m] < scalar(0.0):
                        # a loaded contact keeps its contact length (see contact_law.py)
                        c_lc[base + k] = slot_lc[base + m]
                    bond = slot_bond[base + m]
                    if bond >= 0:
                        if bond_intact[bond] != 0:
                            c_bond[base + k] = bond
        # an intact bond whose contact vanished is broken for good
        for m in range(slots):
            bond = slot_bond[base + m]
            if slot_partner[base + m] >= 0 and bond >= 0:
                if bond_intact[bond] != 0:
                    kept = int(0)
                    for k in range(n_found):
                        if c_bond[base + k] == bond:
                            kept = 1
                    if kept == 0:
                        bond_intact[bond] = 0
                        ev = wp.atomic_add(event_count, 0, 1)
                        if ev < event_bond.shape[0]:
                            event_bond[ev] = bond
                            event_step[ev] = step_index[0]
                            event_mode[ev] = BREAK_LOST
                        else:
                            wp.atomic_or(status, 0, STATUS_EVENT_OVERFLOW)

    return narrowphase
