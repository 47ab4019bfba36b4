"""Step a run from its newest checkpoint one step at a time and report the contact that trips the
overlap guard: node, bodies, segment, contact length, gap history.

    python benchmarks/diagnose_overlap.py RUN_DIR STOP_STEP FAST_FORWARD_TO_STEP

Each line of the history: step, slot, gap (m), contact length (m), partner body, partner segment,
bond (-1 none), normal force (N/m), wedge half (0 none, 1 previous, 2 next).

The run is fast-forwarded without its records: right for a phase whose controls do not change
between records (the oedometer's loading: the fast-forwarded reference stopped at the very step
the recorded run did, 1 392 926). Used for docs/shear_and_oedometer.md, "Oedometer reference on
one CPU core".
"""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import restored_scene  # noqa: E402

from gouge_warp.errors import InstabilityError  # noqa: E402

run = Path(sys.argv[1]); until = int(sys.argv[2])
# (restored as `gouge-warp resume` restores it: a sample this machine regenerates a few nm away
# from the checkpoint's, as the H100's oedometer of 2026-12-22 is here, goes on with the
# checkpoint's polygons; the script built its scene from config.json before, and refused it)
scene = restored_scene(str(run), "cpu")
m, st, c = scene.model, scene.state, scene.state.contacts
print("from step", st.step, "overlap_limit", m.overlap_limit, "penetration_limit", m.penetration_limit)
S = m.slots
hist = []
ff = int(sys.argv[3])
scene.sim.check_interval = 500
scene.sim.run(st, scene.control, ff - st.step)
scene.sim.check_interval = 1
print("fast-forwarded to", st.step, flush=True)
def worst():
    gap = c.slot_gap.numpy(); lc = c.slot_lc.numpy(); part = c.slot_partner.numpy()
    act = (lc > 0) & (part >= 0)
    k = np.flatnonzero(act)[np.argmin(gap[act])]
    return (k, gap[k], lc[k], part[k], int(c.candidate_segment.numpy()[k]), int(c.slot_bond.numpy()[k]),
            float(c.slot_fn.numpy()[k]), int(c.slot_wedge.numpy()[k]))
while st.step < until:
    try:
        scene.sim.run(st, scene.control, 1)
    except InstabilityError as e:
        print("TRIPPED at", st.step, e); break
    k, g, lc, p, seg, bond, fn, wedge = worst()
    hist.append((st.step, k, g, lc, p, seg, bond, fn, wedge))
    if g < -0.6 * m.overlap_limit and len(hist) % 20 == 0:
        print(hist[-1])
for h in hist[-40:]:
    print(h)
k = hist[-1][1]; node = k // S
a = int(m.node_body_np[node]); p = hist[-1][4]; seg = hist[-1][5]
print("node", node, "body", a, "partner", p, "segment", seg, "segment body", int(m.node_body_np[seg]))
print("node prev/next", int(m.node_prev_np[node]), int(m.node_next_np[node]), "seg_len prev/next",
      m.seg_length_np[m.node_prev_np[node]], m.seg_length_np[node])
print("partner segment length", m.seg_length_np[seg], "kinematic a/p", m.body_kinematic_np[a], m.body_kinematic_np[p])
print("slots of the node:", c.slot_partner.numpy()[node*S:(node+1)*S], c.slot_gap.numpy()[node*S:(node+1)*S], c.slot_lc.numpy()[node*S:(node+1)*S], c.slot_fn.numpy()[node*S:(node+1)*S])
for nb in (int(m.node_prev_np[node]), int(m.node_next_np[node])):
    print("neighbour", nb, c.slot_partner.numpy()[nb*S:(nb+1)*S], c.slot_gap.numpy()[nb*S:(nb+1)*S], c.slot_lc.numpy()[nb*S:(nb+1)*S])
q = st.body_q.numpy(); off = st.node_offset.numpy()
print("body a pose", q[a], "partner pose", q[p], "node world", q[a,:2] + off[node])
print("body areas", m.body_area_np[a], m.body_area_np[p], "n nodes of a", m.body_node_start_np[a+1]-m.body_node_start_np[a])
np.save("/tmp/diag_local_a.npy", m.node_local_np[m.body_node_start_np[a]:m.body_node_start_np[a+1]])
