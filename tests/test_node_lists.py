"""Each node's candidate list (kernels/broadphase.py) changes the speed, never the result.

A node reads the segments its list took from its cell at the last grid build instead of the
whole cell. These runs move fast enough to rebuild often, break bonds (a partner that was
bonded becomes free mid-window), cross a periodic seam, and overflow small lists; with lists,
with lists too small for most nodes, and without lists they must end in the same state: bit for
bit on the CPU (a cell lists its segments in id order, and a list keeps that order); on CUDA a
cell's order is that of the binning atomics in every run, so there they agree to round-off.
"""

import numpy as np
from scenes import make, random_packing
from test_stability import _colliding_discs

from gouge_warp.kernels.types import StatusEntry
from gouge_warp.model import ContactOptions
from gouge_warp.simulator import Simulator

A = 20e-6  # hexagon size, m (as in test_stability)


def _final(model, state):
    c = state.contacts
    n = int(state.event_count.numpy()[0])
    return dict(q=state.body_q.numpy(), qd=state.body_qd.numpy(), intact=state.bond_intact.numpy(),
                partner=c.slot_partner.numpy(), tangential=c.slot_tangential.numpy(), fn=c.slot_fn.numpy(),
                gap=c.slot_gap.numpy(),
                events=np.stack([state.event_step.numpy()[:n], state.event_bond.numpy()[:n]], axis=1))


def nudge(state):
    """One ulp more x-velocity for body 0: a change of the size that another summation order
    makes, to measure how far a run carries round-off (the reference of `_same` on CUDA)."""
    qd = state.body_qd.numpy()
    qd[0, 0] = np.nextafter(qd[0, 0], np.inf)
    state.body_qd.assign(qd)


def _same(device, a, b, nudged=None):
    """a and b end alike: bit for bit on the CPU and in every integer array (on CUDA the log of
    broken bonds step by step, in any order within a step); on CUDA each float
    array within 100 times the largest difference that `nudged` (the run of a, one ulp apart at
    the start) has from a, the round-off this run amplifies, or within rtol 1e-9 without it. A
    missed or doubled contact moves a cascade by orders of magnitude more than either."""
    for key in a:
        if key == "events" and device != "cpu":
            # (the breaks of one step are logged in the order of the threads' atomics: compare
            # each step's set of broken bonds)
            assert np.array_equal(*(e[np.lexsort((e[:, 1], e[:, 0]))] for e in (a[key], b[key]))), key
        elif device == "cpu" or a[key].dtype.kind in "iu":
            assert np.array_equal(a[key], b[key]), key
        elif nudged is None:
            np.testing.assert_allclose(a[key], b[key], rtol=1e-9, atol=1e-12, err_msg=key)
        else:
            scale = np.abs(a[key] - nudged[key]).max(initial=0.0)
            worst = np.abs(a[key] - b[key]).max(initial=0.0)
            print(f"{key}: {worst:.3g} apart, round-off reference {scale:.3g}")
            assert worst <= 100.0 * scale + 1e-12 * np.abs(a[key]).max(initial=0.0), key


def _cascade(device, capacity, steps=None, nudged=False):
    model, duration = _colliding_discs(device, options=ContactOptions(node_list_capacity=capacity))
    sim = Simulator(model, check_interval=100)
    state, control = model.state(), model.control()
    if nudged:
        nudge(state)
    sim.run(state, control, steps or int(duration / sim.dt))
    return model, sim, state, control


def test_lists_change_nothing_in_a_breakage_cascade(device):
    """Two bonded discs smashed into fragments: lists of 16, lists of 2 (most nodes overflow
    theirs and read their cells) and no lists give the same end state."""
    runs = {cap: _cascade(device, cap) for cap in (16, 2, 0)}
    model, _, state, _ = runs[16]
    assert (~state.bond_intact.numpy()[: model.n_bonds].astype(bool)).mean() > 0.5  # the bonds did break
    assert int(state.status.numpy()[StatusEntry.REBUILDS]) > 10  # and the grid was rebuilt many times
    counts = {cap: r[2].contacts.node_list_count.numpy() for cap, r in runs.items()}
    assert (counts[16] >= 0).mean() > 0.99  # the lists were in use
    assert (counts[2] < 0).any() and (counts[2] >= 0).any()  # some nodes overflowed, some did not
    assert (counts[0] == -1).all()  # (no lists: every node reads its cell)
    ref = _final(model, state)
    nudged = None
    if device != "cpu":  # (the round-off reference: the run with lists of 16 again, one ulp apart)
        n_model, _, n_state, _ = _cascade(device, 16, nudged=True)
        nudged = _final(n_model, n_state)
    for cap in (2, 0):
        _same(device, ref, _final(runs[cap][0], runs[cap][2]), nudged)


def test_lists_change_nothing_across_a_periodic_seam(device):
    """Hexagons imploding in a periodic strip while drifting across its seam at 400 m/s."""
    out = {}
    for cap in (16, 0):
        period = 5 * 2.2 * A
        b = random_packing(5, A, seed=4, jitter=0.1, speed=2.0, periodic_x=(0.0, period))
        yc = np.mean([s.vertices[:, 1].mean() for s in b.bodies])
        for s in b.bodies:
            s.velocity = (s.velocity[0] + 400.0, s.velocity[1] - 5e5 * (s.vertices[:, 1].mean() - yc),
                          s.velocity[2])
        b.set_domain(0.0, -2 * A, period, period + 2 * A)
        model, sim, state, control = make(b, device, gamma=0.0, mu_p=0.3,
                                          options=ContactOptions(node_list_capacity=cap))
        loaded = 0
        for _ in range(60):
            sim.run(state, control, 50)
            loaded += int((state.contacts.slot_lc.numpy() > 0).sum())
        assert int(state.status.numpy()[StatusEntry.REBUILDS]) > 10
        print(f"\nseam run: {loaded} loaded contacts in 60 samples")
        assert loaded > 100  # the packing came into contact
        out[cap] = _final(model, state)
    _same(device, out[16], out[0])


def test_a_restored_state_makes_its_lists_again_and_goes_on_alike(device):
    """The lists are not checkpointed: a State loaded from another's arrays between two grid
    builds makes them from the loaded grid and the poses of its build, and its next steps are
    those of the State it came from."""
    model, sim, state, control = _cascade(device, 16, steps=1500)
    assert not np.array_equal(state.contacts.build_q.numpy(), state.body_q.numpy())  # mid-window
    restored = model.state()
    restored.load_arrays(state.arrays())
    counts = restored.contacts.node_list_count.numpy()
    assert (counts >= 0).mean() > 0.99
    sim.run(state, control, 1500)
    sim.run(restored, control, 1500)
    _same(device, _final(model, state), _final(model, restored))

