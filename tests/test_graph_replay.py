"""The step replayed as a captured graph (a CUDA graph, or on the CPU Warp's captured launch
list) with or without the conditional node around the rebuild's launches, and the launches
replayed one by one from Python: four ways to run the same kernels in the same order, which must
end in the same state (bit for bit on the CPU; on CUDA the binning atomics order a cell
differently in each run, so there to round-off). The run rebuilds its grid often and breaks
most of its bonds, so the conditional node is taken and skipped many times."""

from test_node_lists import _final, _same, nudge
from test_stability import _colliding_discs

from gouge_warp.kernels.types import StatusEntry
from gouge_warp.simulator import Simulator

WAYS = {"graph, conditional rebuild": dict(use_graph=True, conditional_rebuild=True),
        "graph, every launch": dict(use_graph=True, conditional_rebuild=False),
        "graphs of 5 steps": dict(use_graph=True, graph_steps=5),
        "recorded launches": dict(use_graph=False)}


def _run(device, nudged=False, **kw):
    model, duration = _colliding_discs(device)
    sim = Simulator(model, check_interval=100, **kw)
    state, control = model.state(), model.control()
    if nudged:
        nudge(state)
    n = int(duration / sim.dt)
    sim.run(state, control, n - 7)
    for _ in range(7):  # (single steps: the one-step graph)
        sim.step(state, control)
    return model, sim, state


def test_graph_and_recorded_launches_end_alike(device):
    runs = {name: _run(device, **kw) for name, kw in WAYS.items()}
    model, sim, state = runs["graph, conditional rebuild"]
    assert sim.use_graph and sim.conditional_rebuild
    assert int(state.status.numpy()[StatusEntry.REBUILDS]) > 10
    assert (~state.bond_intact.numpy()[: model.n_bonds].astype(bool)).mean() > 0.5
    ref = _final(model, state)
    nudged = None
    if device != "cpu":  # (the round-off reference: the first way again, one ulp apart)
        n_model, _, n_state = _run(device, nudged=True, **WAYS["graph, conditional rebuild"])
        nudged = _final(n_model, n_state)
    for name in ("graph, every launch", "graphs of 5 steps", "recorded launches"):
        _same(device, ref, _final(runs[name][0], runs[name][2]), nudged)


def test_default_replay_is_the_graph_with_the_conditional_on_the_cpu_only(device):
    model, _ = _colliding_discs(device)
    sim = Simulator(model)
    assert sim.use_graph
    assert sim.conditional_rebuild == (device == "cpu")
