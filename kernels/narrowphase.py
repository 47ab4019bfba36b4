"""Narrowphase: two-pass node-to-segment contact detection with per-node contact slots.

Each node P of body A looks at the segments listed in its grid cell. For a segment S of another
body B it projects P on S; the candidate is kept when the projection falls on S, the signed gap
lies in [-penetration_limit, detection], and S faces P (S's outward normal points against P's
vertex normal: without this a node at a corner would also "touch" the partner's side that runs
through the same point, with zero gap). A node below a concave corner V of B, where it projects on
neither side, takes V itself (gap -|P - V|, normal along V - P). Per partner body the candidate with the smallest |gap|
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

from .broadphase import cell_function, grid_struct
from .data import log_break, structs_for, waits
from .types import KERNEL_OPTIONS, BreakMode, Status, StatusEntry, types_for

PROJECTION_TOLERANCE = 1e-6  # relative to the segment length
BONDED_PROJECTION_TOLERANCE = 0.5  # for partners the node is bonded to (see find_partner_segment)
TIE_EPS = 1e-6  # relative facing tie-break (m per m of segment length)


@functools.cache
def candidates_struct(precision: str):
    """This step's contact candidates, ``slots`` per node (written here, read by the law)."""
    T = types_for(precision)
    scalar, vec2 = T.scalar, T.vec2

    @wp.struct
    class Candidates:
        partner: wp.array(dtype=wp.int32)  # partner body, -1 for none
        segment: wp.array(dtype=wp.int32)  # the partner segment (its first node) the node projects on
        gap: wp.array(dtype=scalar)  # signed gap along the segment's normal, m (negative: overlap)
        normal: wp.array(dtype=vec2)  # the segment's outward normal (from B toward the node)
        arm_b: wp.array(dtype=vec2)  # the projection point relative to B's centroid, m
        xi: wp.array(dtype=scalar)  # the projection's distance from the segment's first node, m
        tangential: wp.array(dtype=scalar)  # carried elastic tangential gap of a free contact, m
        lc: wp.array(dtype=scalar)  # carried contact length of a loaded contact, m (else 0)
        bond: wp.array(dtype=wp.int32)  # the intact bond this contact continues, -1 for none
        wedge: wp.array(dtype=wp.int32)  # the carried wedge half of a loaded free contact (see contact_law)
        score: wp.array(dtype=scalar)  # |gap| plus the facing tie-break: the best segment wins

    return Candidates


@functools.cache
def detection_struct(precision: str):
    scalar = types_for(precision).scalar

    @wp.struct
    class Detection:
        detection: scalar  # a candidate's gap must be below this, m
        penetration_limit: scalar  # candidates deeper than this are far sides, not contacts, m
        new_contact_limit: scalar  # a contact not known last step must be shallower than this, m
        tie_eps: scalar  # facing tie-break, m per m of segment length
        period: scalar  # period along x, m (periodic models)

    return Detection


@functools.cache
def build(precision: str, periodic: bool, batched: bool = False, slots: int = 4, bonded: bool = True,
          lists: bool = True):
    """The narrowphase kernel of one variant. ``slots`` (contact slots per node) is compiled in,
    so the loops over a node's slots unroll (Warp's dynamic ``range`` loop costs more than the
    work in these short loops on the CPU); ``bonded=False`` (a model without bonds) drops the
    bond lookups and the LOST-bond check; ``lists=False`` (no node lists) always reads the cell."""
    SLOTS = int(slots)
    T = types_for(precision)
    S = structs_for(precision)
    Grid, GridLayout = grid_struct(precision)
    Candidates = candidates_struct(precision)
    Detection = detection_struct(precision)
    scalar, vec2, vec3 = T.scalar, T.vec2, T.vec3
    # a node's candidates, as locals: partner body and history slot of each (-1: none)
    SlotIndex = wp.types.vector(length=SLOTS, dtype=wp.int32)

    cell_of = cell_function(precision, periodic)

    # (The helpers called per cell item take arrays, not structs: a wp.func receives its
    # arguments by value, and struct copies per candidate segment slowed the CPU path.)
    @wp.func
    def beyond_reach(qa: vec3, qb: vec3, arm_a: vec2, radius_b: scalar, floor: scalar, own_segment: int,
                     det: Detection):
        """1 when no segment of body B can give node P a candidate: a candidate's projection
        lies on a segment (within round-off), every point of which is within B's radius of its
        centroid, and its |gap| is at most the detection distance or the depth the history
        allows (-floor); so P farther than radius + that reach from B's centroid finds nothing.
        A bonded partner (projected on its segment's line, up to half a segment beyond) is never
        ruled out this way. The margin (1e-4 of the reach) keeps round-off from ruling out a
        candidate the full test would keep, so the result is exactly that of testing every
        segment."""
        far = int(0)
        if own_segment < 0:
            dc = vec2(qb[0] - qa[0], qb[1] - qa[1]) - arm_a
            if wp.static(periodic):
                dc = vec2(dc[0] - det.period * wp.round(dc[0] / det.period), dc[1])
            reach = (radius_b + wp.max(det.detection, -floor)) * scalar(1.0001)
            if wp.dot(dc, dc) > reach * reach:
                far = 1
        return far

    @wp.kernel(**KERNEL_OPTIONS)
    def narrowphase(
        contour: S.Contour,
        bodies: S.Bodies,
        bonds: S.Bonds,
        grid: Grid,
        detections: wp.array(dtype=Detection),
        body_q: wp.array(dtype=vec3),
        frames: S.NodeFrames,
        history: S.Slots,
        cand: Candidates,
        log: S.EventLog,
        info: S.StepInfo,
    ):
        i = wp.tid()
        a = contour.node_body[i]
        w = bodies.world[a]  # the node's world: its cells list only that world's segments
        if wp.static(batched):
            if waits(info, w):
                return
        det = detections[w]
        base = i * wp.static(SLOTS)
        found_partner = SlotIndex(-1)  # (written to cand.partner at the end)
        found_hist = SlotIndex(-1)
        # last step's partners, read once: every run of a body's segments looks b up in them
        hist_partner = SlotIndex(-1)
        for m in range(wp.static(SLOTS)):
            hist_partner[m] = history.partner[base + m]
        kin_a = bodies.kinematic[a]
        qa = body_q[a]
        ca = vec2(qa[0], qa[1])
        arm_a = frames.offset[i]
        nv = frames.normal[i]
        # The segments to test: the node's own list (kernels/broadphase.py), or its whole cell
        # when it has none; the list holds every segment of the cell the tests below can keep,
        # in the cell's order.
        n_list = int(-1)
        if wp.static(lists):
            n_list = grid.list_count[i]
        # the arrays the item loop reads, as locals: on the CPU an array read through a struct
        # argument inside a loop costs more than one through a local (as in contact_law)
        cell_items = grid.cell_items
        start = int(0)
        n_items = int(0)
        if n_list >= 0:
            cell_items = grid.list_items
            start = i * grid.list_capacity
            n_items = n_list
        else:
            layout = grid.layout[w]
            cell = cell_of(ca + arm_a - layout.origin, layout)
            start = cell * grid.capacity
            n_items = wp.min(grid.cell_count[cell], grid.capacity)
        node_body = contour.node_body
        node_next = contour.node_next
        node_prev = contour.node_prev
        kinematic = bodies.kinematic
        offset = frames.offset
        cand_score = cand.score
        cand_segment = cand.segment
        n_found = int(0)
        overflow = int(0)
        # What the history says about a partner, and whether the partner is out of reach,
        # depend on the partner only: a cell lists a body's segments one after another, so both
        # are decided once per run of the same body.
        known_b = int(-1)
        qb = qa  # the partner's pose, read once per run of its segments
        floor = scalar(0.0)
        own_segment = int(-1)
        known_hist = int(-1)
        out_of_reach = int(0)
        # (a while loop: Warp's dynamic range() iterator cost more than the rejected items' work)
        j = int(0)
        while j < n_items:
            seg = cell_items[start + j]
            j = j + 1
            b = node_body[seg]
            if b == a:
                continue
            if kin_a != 0 and kinematic[b] != 0:
                continue
            if b != known_b:
                qb = body_q[b]
                # What last step's history says about b: the deepest gap a candidate may have (a
                # known contact may deepen slowly, a new one must start shallow), and the segment
                # of an intact bond with b (-1: none). (Partners are unique among a node's slots.)
                known_hist = int(-1)
                for m in range(wp.static(SLOTS)):
                    if hist_partner[m] == b:
                        known_hist = m
                floor = -det.new_contact_limit
                own_segment = int(-1)
                if known_hist >= 0:
                    floor = wp.max(-det.penetration_limit,
                                   wp.min(history.gap[base + known_hist], scalar(0.0)) - det.new_contact_limit)
                    if wp.static(bonded):
                        pb = history.bond[base + known_hist]
                        if pb >= 0:
                            if bonds.intact[pb] != 0:
                                own_segment = bonds.segment[pb]
                known_b = b
                out_of_reach = beyond_reach(qa, qb, arm_a, bodies.radius[b], floor, own_segment, det)
            if out_of_reach != 0:
                continue
            # An intact bond stays on the segment it was made on: at a vertex where three
            # subgrains meet, B's other edge through the same point is nearer in |gap| as soon
            # as the face is loaded, and the bond would jump there (softer, sheared, weaker).
            # (Tested before any projection: B's other segments cost nothing.)
            if own_segment >= 0:
                if seg != own_segment:
                    continue
            # Relative coordinates first (float64 centroid difference), then the small offsets:
            # gaps of 1e-9 m stay resolved at mm distances from the origin.
            d0 = vec2(qb[0] - qa[0], qb[1] - qa[1]) + offset[seg] - arm_a
            if wp.static(periodic):
                d0 = vec2(d0[0] - det.period * wp.round(d0[0] / det.period), d0[1])
            edge = offset[node_next[seg]] - offset[seg]
            len2 = wp.dot(edge, edge)
            t = -wp.dot(d0, edge) / len2
            # A node sitting on a vertex of B (shared vertices of a tessellated grain) must not
            # fall between B's two segments through round-off. A node bonded to B sits at the
            # end of B's edge: the first tangential micro-slip would take it off the edge and
            # break the bond for nothing, so bonded partners are projected on the edge's line.
            tol = scalar(PROJECTION_TOLERANCE)
            if own_segment >= 0:
                tol = scalar(BONDED_PROJECTION_TOLERANCE)
            # P beyond S's first node V where B's corner at V is concave (a tooth root, the
            # notch of a non-convex subgrain), and beyond the end of B's previous side as well:
            # P is inside B, nearest to V itself, and neither side's projection holds it. Without
            # this vertex candidate such a node carried no force however deep it sank, and the
            # whole overlap came back at once when it left the region (docs/model.md "Concave
            # corners").
            vertex = int(0)
            s_p = int(-1)  # B's previous side (ending at V) and its edge, read once for both uses
            e_p = vec2(scalar(0.0), scalar(0.0))
            lp2 = scalar(0.0)
            if t < -tol and own_segment < 0:
                s_p = node_prev[seg]
                e_p = offset[seg] - offset[s_p]
                lp2 = wp.dot(e_p, e_p)
                if lp2 > scalar(0.0) and e_p[0] * edge[1] - e_p[1] * edge[0] < scalar(0.0):
                    if wp.dot(d0, e_p) / lp2 < -tol:  # beyond the previous side's end (V - P = d0)
                        vertex = 1
            if vertex == 0:
                if t < -tol or t > scalar(1.0) + tol:
                    continue
            if tol == scalar(PROJECTION_TOLERANCE):
                t = wp.clamp(t, scalar(0.0), scalar(1.0))
            seg_len = wp.sqrt(len2)
            tang = edge / seg_len
            nrm = vec2(tang[1], -tang[0])
            gap = -wp.dot(d0, nrm)
            if vertex != 0:
                # the overlap is P's distance to V, along V - P: continuous with either side's
                # gap where P crosses that side's normal through V, so the penalty stays one
                # potential. The candidate is reported on the side whose normal V - P is nearer
                # (its end at V): the wedge of contact_law reads the segment, and each side's
                # own region continues it without a jump.
                n_s = nrm  # S's own normal
                dist = wp.length(d0)
                nrm = d0 / dist
                gap = -dist
                l_p = wp.sqrt(lp2)
                n_p = vec2(e_p[1] / l_p, -e_p[0] / l_p)
                if wp.dot(nrm, n_p) > wp.dot(nrm, n_s):
                    seg = s_p
                    edge = e_p
                    len2 = l_p * l_p
                    seg_len = l_p
                    t = scalar(1.0)
                else:
                    t = scalar(0.0)
            if gap > det.detection:
                continue
            facing = wp.dot(nrm, nv)
            if gap > scalar(0.0) or own_segment >= 0 or info.step_index[w] == 0:
                # (P in front of S's line, an intact bond's own segment, and the first step's
                # detection, which makes the bonds at the tessellation's shared vertices, corner
                # on corner everywhere: the plain facing test. A gap of exactly zero is an
                # overlap's limit and goes below, so that a node on B's corner is on B's side
                # whichever sign round-off gives its gap.)
                if facing >= scalar(0.0):
                    continue
            else:
                # An overlap (P below S's line) is not filtered by facing, which would drop a
                # loaded contact the moment S turns past 90 degrees from P's normal, whatever its
                # gap, and let the node jump to a deeper side (docs/model.md "Jumps at a
                # partner's corner"). S is dropped only as B's far side (more than 60 degrees
                # from facing P), or when P is beside B's corner rather than inside B: in front
                # of the line of a neighbouring side of S across a convex corner (B is convex
                # there). A node exactly on B's corner is on B's side at zero gap: no force, the
                # limit of its neighbours just inside and just outside.
                if facing > scalar(0.5):
                    continue
                outside = int(0)
                for side in range(2):
                    s2 = node_prev[seg]
                    if side == 1:
                        s2 = node_next[seg]
                    e2 = offset[node_next[s2]] - offset[s2]
                    l2 = wp.length(e2)
                    # only where B's corner between S and that side is convex (a wall's tooth
                    # root is concave: P inside there is in front of the other side's line)
                    turn = edge[0] * e2[1] - edge[1] * e2[0]
                    if side == 0:
                        turn = e2[0] * edge[1] - e2[1] * edge[0]
                    if l2 > scalar(0.0) and turn > scalar(0.0):
                        n2 = vec2(e2[1] / l2, -e2[0] / l2)
                        d2 = vec2(qb[0] - qa[0], qb[1] - qa[1]) + offset[s2] - arm_a
                        if wp.static(periodic):
                            d2 = vec2(d2[0] - det.period * wp.round(d2[0] / det.period), d2[1])
                        if -wp.dot(d2, n2) > scalar(0.0):
                            outside = 1
                if outside != 0:
                    continue
            # Overlaps change by a tiny amount per step: a contact may deepen slowly, but a new
            # contact, or a known partner's gap jumping deeper, is B's far side seen through A (or
            # through a concave corner, or after P slid off the near segment), never a contact.
            if gap < floor:
                continue
            score = wp.abs(gap) + det.tie_eps * seg_len * (scalar(1.0) + facing)
            # this partner's candidate slot, opened if new with a score any segment beats (-1:
            # the node's slots are full)
            slot = int(-1)
            for k in range(wp.static(SLOTS)):  # (slots past n_found hold -1, never a body)
                if found_partner[k] == b:
                    slot = k
            if slot < 0:
                if n_found < wp.static(SLOTS):
                    slot = n_found
                    n_found = n_found + 1
                    found_partner[slot] = b
                    found_hist[slot] = known_hist
                    cand_score[base + slot] = score + scalar(1.0)
            if slot < 0:
                overflow = overflow + 1
            if slot >= 0:
                # an exact tie goes to the lower segment id: the cell's order (atomics on CUDA)
                # must not choose the contact
                best = cand_score[base + slot]
                if score < best or (score == best and seg < cand_segment[base + slot]):
                    cand_score[base + slot] = score
                    cand_segment[base + slot] = seg
                    cand.gap[base + slot] = gap
                    cand.normal[base + slot] = nrm
                    # the contact point on B, relative to B's centroid
                    cand.arm_b[base + slot] = offset[seg] + t * edge
                    # the projection's distance along S from its first node (m): a bond's
                    # tangential gap is its change since the bond was made
                    cand.xi[base + slot] = t * seg_len
        if overflow > 0:
            wp.atomic_or(info.status, 0, int(Status.SLOT_OVERFLOW))
            wp.atomic_max(info.status, StatusEntry.NEEDED_SLOTS, n_found + overflow)
        for k in range(wp.static(SLOTS)):
            cand.partner[base + k] = found_partner[k]
        # Carry last step's tangential gap, contact length and wedge half (loaded contacts only)
        # and intact bond of the same partner (history slot found_hist[k] of candidate k) into
        # this step's candidates. (Inline, as the lost-bond check below: a helper takes its
        # arrays by value, and that copying cost more than the work here.)
        for k in range(wp.static(SLOTS)):
            if k < n_found:
                tangential = scalar(0.0)
                lc = scalar(0.0)
                wedge = int(0)
                bond = int(-1)
                m = found_hist[k]
                if m >= 0:
                    tangential = history.tangential[base + m]
                    if history.gap[base + m] < scalar(0.0):
                        # a loaded contact keeps its contact length (see contact_law.py)
                        lc = history.lc[base + m]
                        wedge = history.wedge[base + m]
                    if wp.static(bonded):
                        pb = history.bond[base + m]
                        if pb >= 0:
                            if bonds.intact[pb] != 0:
                                bond = pb
                cand.tangential[base + k] = tangential
                cand.lc[base + k] = lc
                cand.wedge[base + k] = wedge
                cand.bond[base + k] = bond
        if wp.static(bonded):
            # An intact bond whose contact was not found this step is broken for good (LOST): a
            # history slot that no candidate continues (a bond belongs to one slot, so a
            # candidate continues the bond exactly when it continues the slot).
            for m in range(wp.static(SLOTS)):
                bond = history.bond[base + m]
                if hist_partner[m] >= 0 and bond >= 0:
                    if bonds.intact[bond] != 0:
                        kept = int(0)
                        for k in range(wp.static(SLOTS)):
                            if k < n_found and found_hist[k] == m:
                                kept = 1
                        if kept == 0:
                            bonds.intact[bond] = 0
                            log_break(log, bond, int(BreakMode.LOST), info.step_index[w], info.status)

    return narrowphase


def launch(model, state, record: bool = False) -> list:
    """Find this step's contact candidates of every node (one launch, one thread per node)."""
    kern = build(model.precision, model.periodic, model.n_worlds > 1, model.slots, model.bonded,
                 model.node_list_capacity > 0)
    c = state.contacts
    inputs = [model.data.contour, model.data.bodies, state.bonds_data(), c.grid_data(), model.data.detections,
              state.body_q, state.frames_data(), c.slots_data(), c.candidates_data(), state.log_data(),
              state.info_data()]
    cmd = wp.launch(kern, dim=model.n_nodes, inputs=inputs, device=model.device, record_cmd=record)
    return [cmd] if record else []
