"""Batched worlds (gouge_warp/batch.py, scenarios/batch_run.py): each world of a batch gives the
run it would give alone, bit for bit on the CPU."""

import json

import h5py
import numpy as np
import pytest

from gouge_warp.scenarios import scene_class
from gouge_warp.scenarios.batch_run import run_batched
from gouge_warp.scenarios.runner import resume_run, run_scene

# short cases that reach every phase of each scene (benchmarks/compare_paths.py's, shortened)
CASES = {
    # (a 60 um disc broken at 1 m/s: it runs to its end, summary and plots included)
    "brazilian": ("quick", None, dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.004,
                                      record_strain=1e-4)),
    "oedometer": ("small", 2500, dict(approach_velocity=5, wall_velocity=5)),
    "shear": ("small", 12000, dict(approach_velocity=5, ramp_time=2e-6, hold_window=1e-6, max_hold_time=3e-6,
                                   shear_velocity=1)),
}


def scene(name, device, **kw):
    preset, steps, extra = CASES[name]
    cls = scene_class(name)
    cfg = cls.configure(preset, None, dict(max_steps=steps, vtk=False, device=device, checkpoint_every_s=1e9,
                                           snapshot_every=10) | extra | kw)
    return cls(cfg)


def final_checkpoint(run_dir):
    path = sorted((run_dir / "checkpoints").glob("*.h5"))[-1]
    with h5py.File(path, "r") as f:
        data = {k: f["state"][k][()] for k in f["state"]} | {f"control/{k}": f["control"][k][()] for k in f["control"]}
        counts, cap = data["cell_count"], f.attrs.get("fingerprint_json")
    cap = json.loads(cap)["cell_capacity"]
    items = data.pop("cell_items").reshape(-1, cap)
    # entries past a cell's count are stale (never read): compare the listed ones only
    data["cell_items"] = np.where(np.arange(cap)[None, :] < np.minimum(counts, cap)[:, None], items, -1)
    return data


def series(run_dir):
    return np.genfromtxt(run_dir / "series.csv", delimiter=",", names=True)


# (a different contact law in one world: per-world parameters)
MEMBERS = {"brazilian": [dict(seed=0), dict(seed=1), dict(seed=1, k_n=3e15, c_bond=250e6)],
           "oedometer": [dict(seed=0), dict(seed=1)],
           "shear": [dict(seed=0), dict(seed=2)]}


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_world_of_a_batch_is_its_single_run(tmp_path, name, device):
    members = MEMBERS[name]
    outs = [tmp_path / f"world{k}" for k in range(len(members))]
    results = run_batched([scene(name, device, **m) for m in members], outs, progress=False)
    assert not [r for r in results if isinstance(r, BaseException)], results
    for k, m in enumerate(members):
        alone = tmp_path / f"alone{k}"
        run_scene(scene(name, device, **m), alone, progress=False)
        a, b = series(outs[k]), series(alone)
        assert a.shape == b.shape and len(a) > 5
        if device == "cpu":
            assert (outs[k] / "series.csv").read_text() == (alone / "series.csv").read_text()
            ca, cb = final_checkpoint(outs[k]), final_checkpoint(alone)
            assert sorted(ca) == sorted(cb)
            for key in ca:
                assert np.array_equal(ca[key], cb[key]), (name, k, key)
        else:
            # CUDA: the order of the atomics differs between any two runs; the curves agree closely
            # (a column may be NaN where it is undefined, e.g. the inertial number before the
            # shear: NaN must sit in the same records, and never passes a tolerance)
            for col in a.dtype.names:
                nan_a, nan_b = np.isnan(a[col]), np.isnan(b[col])
                assert np.array_equal(nan_a, nan_b), (name, k, col, "NaN in other records")
                fa, fb = a[col][~nan_a], b[col][~nan_b]
                scale = np.abs(fb).max(initial=0.0) + 1e-30
                assert np.abs(fa - fb).max(initial=0.0) <= 1e-3 * scale, (name, k, col)
    if len({m.get("seed") for m in members}) > 1:  # different samples: different runs
        assert (outs[0] / "series.csv").read_text() != (outs[1] / "series.csv").read_text()


def test_a_batched_member_stopped_at_a_limit_resumes_alone(tmp_path):
    """A member's checkpoint is its single run's: `gouge-warp resume` continues it alone to the
    same end as an uninterrupted single run."""
    outs = [tmp_path / "w0", tmp_path / "w1"]
    res = run_batched([scene("brazilian", "cpu", seed=0, max_steps=500), scene("brazilian", "cpu", seed=1,
                                                                               max_steps=800)], outs, progress=False)
    assert res[0]["stopped"] and res[0]["steps"] < res[1]["steps"]  # (world 1 goes on to its own limit)
    assert resume_run(outs[0], progress=False, overrides={"max_steps": 800}) == 0
    run_scene(scene("brazilian", "cpu", seed=0, max_steps=800), tmp_path / "alone", progress=False)
    assert (outs[0] / "series.csv").read_text() == (tmp_path / "alone" / "series.csv").read_text()


def test_a_member_that_fails_ends_alone_and_the_others_finish(tmp_path, monkeypatch):
    bad = scene("brazilian", "cpu", seed=1, max_steps=3000)

    def broken():
        raise RuntimeError("a measure that fails on purpose")

    monkeypatch.setattr(bad, "measure", broken)
    outs = [tmp_path / "w0", tmp_path / "w1", tmp_path / "w2"]
    res = run_batched([scene("brazilian", "cpu", seed=0), bad, scene("brazilian", "cpu", seed=2)], outs,
                      progress=False)
    assert isinstance(res[1], RuntimeError)
    for k in (0, 2):  # the others ran to their end, as alone
        assert (outs[k] / "summary.json").exists() and res[k]["steps"] > 1000


def test_a_batch_refuses_worlds_that_cannot_share_the_kernels():
    from gouge_warp.batch import batch_models

    a = scene("brazilian", "cpu")
    b = scene("brazilian", "cpu", precision="float32")
    for s in (a, b):
        from gouge_warp.scenarios.runner import Runner

        Runner(s).build()
    with pytest.raises(ValueError, match="precision"):
        batch_models([a.model, b.model])


def test_cohort_cli_runs_the_members_batched(tmp_path):
    """`gouge-warp run brazilian --seeds 0..1 --batch 2`: the members, batched, are the cohort's
    one-by-one members (the same folders and statistics)."""
    from gouge_warp.cli import main

    sets = []
    for k, v in dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.002,
                     record_strain=1e-4, vtk="false", device="cpu", snapshot_every=0).items():
        sets += ["--set", f"{k}={v}"]
    common = ["run", "brazilian", "--seeds", "0..1", "--workers", "0", "--quiet"]
    assert main(common + ["--batch", "2", "--out", str(tmp_path / "batched")] + sets) == 0
    assert main(common + ["--out", str(tmp_path / "single")] + sets) == 0
    for case in ("case_000_seed=0", "case_001_seed=1"):
        a = (tmp_path / "batched" / case / "series.csv").read_text()
        assert a == (tmp_path / "single" / case / "series.csv").read_text()
        # the batch's figures came from worker processes: the same files, and summary.json after them
        for png in ("stress_strain.png", "damage_strain.png", "disc_final.png"):
            fa, fb = tmp_path / "batched" / case / png, tmp_path / "single" / case / png
            assert fa.stat().st_size > 1000 and fa.read_bytes() == fb.read_bytes(), png
            assert fa.stat().st_mtime <= (tmp_path / "batched" / case / "summary.json").stat().st_mtime
    sa = json.loads((tmp_path / "batched" / "cohort_stats.json").read_text())
    sb = json.loads((tmp_path / "single" / "cohort_stats.json").read_text())
    assert sa["values"]["diametral_strength_pa"] == sb["values"]["diametral_strength_pa"]


def test_a_world_that_blows_up_fails_alone_and_the_others_are_still_their_single_runs(tmp_path):
    """A contact stiffness far too soft for the loading trips the overlap guard in one world;
    that member fails as it does alone (the same error), and the others, rebuilt into a new
    batch without it, finish as their single runs, bit for bit."""
    from gouge_warp.scenarios.oedometer import OedometerScene

    micro = dict(snapshot_every=0, vtk=False, n_grains=2, box_size=40e-6, grain_diameter=18e-6, max_strain=0.01,
                 wall_velocity=2.0, approach_velocity=2.0, map_strains="0.01", device="cpu")

    def oed(**kw):
        return OedometerScene(OedometerScene.configure("small", None, micro | kw))

    members = [dict(seed=0), dict(k_n=1e11, k_t=1e11, k_bond=1e11)]
    outs = [tmp_path / f"w{k}" for k in range(2)]
    res = run_batched([oed(**m) for m in members], outs, progress=False)
    assert isinstance(res[1], Exception) and "overlap" in str(res[1]), res
    with pytest.raises(Exception) as alone_error:
        run_scene(oed(**members[1]), tmp_path / "alone_soft", progress=False)
    assert str(res[1]) == "world 1: " + str(alone_error.value)  # the same body, step and numbers as alone
    for k in (0,):
        assert (outs[k] / "summary.json").exists()
        run_scene(oed(**members[k]), tmp_path / f"alone{k}", progress=False)
        assert (outs[k] / "series.csv").read_text() == (tmp_path / f"alone{k}" / "series.csv").read_text()


def test_a_world_told_to_wait_is_frozen_while_the_others_step(device):
    """step_until: a world that has taken its steps waits, bit for bit as it was (poses,
    velocities, forces, contacts, clock, step count), while the other world goes on; released,
    it takes the very steps it would have taken without the wait."""
    from gouge_warp.batch import batch_models, batch_state

    def built():
        scenes = [scene("brazilian", device, seed=s) for s in (0, 1)]
        for s in scenes:
            from gouge_warp.scenarios.runner import Runner

            Runner(s, progress=False).build()
        return scenes

    def batch(scenes):
        from gouge_warp.simulator import Simulator

        model = batch_models([s.model for s in scenes])
        state = batch_state(model, [s.state for s in scenes])
        sim = Simulator(model, dt=[s.sim.dt for s in scenes], check_interval=50)
        for w, s in enumerate(scenes):
            lo, hi = model.starts.body[w], model.starts.body[w + 1]
            own = s.control.host_arrays()
            control = model.control()
            for name, values in own.items():
                getattr(control, name + "_np")[lo:hi] = values
        control.push()
        return model, state, sim, control

    fields = ("body_q", "body_qd", "body_f_last", "body_f_sum", "sim_time", "step_index")

    def world(model, state, w):
        lo, hi = model.starts.body[w], model.starts.body[w + 1]
        out = {f: getattr(state, f).numpy()[lo:hi].copy() for f in fields[:4]}
        out["sim_time"] = state.sim_time.numpy()[w]
        out["step_index"] = state.step_index.numpy()[w]
        nlo, nhi = model.starts.slot[w], model.starts.slot[w + 1]
        out["slot_tangential"] = state.contacts.slot_tangential.numpy()[nlo:nhi].copy()
        return out

    # reference: both worlds step 300 times
    model, state, sim, control = batch(built())
    sim.run(state, control, 300)
    ref = world(model, state, 0)
    # world 0 waits after 120 steps while world 1 takes 300; then world 0 takes its last 180
    model, state, sim, control = batch(built())
    state.step_until.assign(np.array([120, 300], dtype=np.int32))
    sim.run(state, control, 120)
    at_120 = world(model, state, 0)
    sim.run(state, control, 180)
    waited = world(model, state, 0)
    for key in at_120:
        assert np.array_equal(at_120[key], waited[key]), key
    assert waited["step_index"] == 120 and state.step_index.numpy()[1] == 300
    state.step_until.assign(np.array([300, 300], dtype=np.int32))
    sim.run(state, control, 180)
    released = world(model, state, 0)
    if device == "cpu":
        for key in ref:
            assert np.array_equal(ref[key], released[key]), key
    else:  # (CUDA: the atomics' order)
        scale = np.abs(ref["body_q"]).max()
        assert np.abs(ref["body_q"] - released["body_q"]).max() <= 1e-9 * scale


def test_the_stage_benchmark_times_a_batch_whose_worlds_all_step(device):
    """benchmarks/stage_times.py --n-worlds must time every world of the batch stepping: a
    cohort's loop sets each world's step_until to its next record, and a world past it is frozen
    (its threads return at once), which would make a batched step look cheap."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "stage_times.py"
    spec = importlib.util.spec_from_file_location("stage_times", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    model, sim, state, control = mod.batched_discs(2, "tiny", device)
    assert model.n_worlds == 2
    before = state.step_index.numpy().copy()
    sim.run(state, control, 7)
    assert (state.step_index.numpy() - before).tolist() == [7, 7]


def test_the_law_bound_only_leaves_out_the_force_scatter(device, monkeypatch):
    """stage_times.py --law-bound times the law with its atomics compiled out: that variant must
    do all of the law's other work (the same contact history, to the bit) and add no force, or
    the difference of the two times would not be what the atomics cost."""
    import importlib.util
    from pathlib import Path

    from gouge_warp.kernels import contact_law

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "common.py"
    # (common.py imports its sibling throughput.py: the benchmarks folder must be on the path,
    # which another test's import of stage_times.py had done for this one until run alone)
    monkeypatch.syspath_prepend(str(path.parent))
    spec = importlib.util.spec_from_file_location("bench_common", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    model, sim, state, control = mod.stage_scene("bonded", 60, device=device)
    sim.run(state, control, 30)  # loaded: every bond and grain contact carries force
    slots = state.contacts.slots_data()
    dt = sim._dt_array(sim.dt)
    outcomes = []
    for scatter in (True, False):
        state.body_f.zero_()
        for cmd in contact_law.launch(model, state, dt, True, scatter=scatter):
            cmd.launch()
        outcomes.append((state.body_f.numpy().copy(), slots.fn.numpy().copy(), slots.ft.numpy().copy()))
    (f_on, fn_on, ft_on), (f_off, fn_off, ft_off) = outcomes
    assert np.abs(f_on).max() > 0.0
    assert not f_off.any()
    assert np.array_equal(fn_on, fn_off) and np.array_equal(ft_on, ft_off)
