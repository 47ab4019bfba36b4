"""Scenes end to end on small configurations: products, resume identity, sweeps."""

import json

import numpy as np
import pytest

from gouge_warp.scenarios.runner import resume_run, run_scene
from gouge_warp.scenarios.brazilian import BrazilianScene

MICRO = dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.004, record_strain=1e-4,
             snapshot_every=10, device="cpu")


def micro(**kw):
    return BrazilianScene(BrazilianScene.configure("quick", None, MICRO | kw))


def test_brazilian_products(tmp_path):
    out = tmp_path / "run"
    summary = run_scene(micro(), out, progress=False)
    for key in ("diametral_strength_pa", "first_failure_strain", "young_modulus_pa", "final_damage", "n_subgrains",
                "n_bonds", "steps", "wall_time_s", "device"):
        assert key in summary
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["seed"] == 0 and cfg["scene"] == "brazilian" and "code_version" in cfg and "device_description" in cfg
    assert set(cfg["libraries"]) == {"numpy", "scipy", "shapely"}  # (a seed's sample depends on them)
    header = (out / "series.csv").read_text().splitlines()[0].split(",")
    assert {"time", "axial_strain", "sigma_eq", "damage"} <= set(header)
    for name in ("stress_strain.png", "damage_strain.png", "disc_final.png", "run.h5", "snapshots.pvd", "run.log"):
        assert (out / name).exists(), name
    assert summary["diametral_strength_pa"] > 0
    # the platen gap holds the two pole overlaps on top of the diameter's own shortening
    data = np.genfromtxt(out / "series.csv", delimiter=",", names=True)
    loaded = data["sigma_eq"] > 0.2 * summary["diametral_strength_pa"]
    assert np.all(data["diameter_strain"][loaded] < data["axial_strain"][loaded])
    assert summary["young_modulus_pa"] > summary["young_modulus_platen_pa"]


def test_brazilian_ends_once_nothing_carries_load(tmp_path):
    """After failure, a stress that stays below unloaded_fraction of the peak for unloaded_strain
    ends the run (end_reason "unloaded"), well before post_failure_strain would; with the rule
    off the same run goes on to post_failure_strain. (unloaded_fraction = 1 makes any
    post-failure record count, so the micro disc, which never flies apart, exercises it.)"""
    kw = dict(max_strain=0.05, snapshot_every=0, vtk=False)
    base = run_scene(micro(**kw, unloaded_fraction=0.0), tmp_path / "off", progress=False)
    assert base["failed"] and base["end_reason"] == "post_failure_strain"
    window, record = 3e-4, MICRO["record_strain"]
    s = run_scene(micro(**kw, unloaded_fraction=1.0, unloaded_strain=window), tmp_path / "on", progress=False)
    assert s["end_reason"] == "unloaded" and s["failed"]
    assert s["diametral_strength_pa"] == base["diametral_strength_pa"]  # the same run up to there
    data = np.genfromtxt(tmp_path / "on" / "series.csv", delimiter=",", names=True)
    past = data["axial_strain"] > s["first_failure_strain"]
    after = data["axial_strain"][past & (data["sigma_eq"] < (1 - 0.3) * s["diametral_strength_pa"])]
    # the stretch starts at the first record after the failure one and lasts window (+ a record)
    assert window <= data["axial_strain"][-1] - after[0] <= window + 2.5 * record
    assert s["steps"] < base["steps"]


def test_unloaded_stretch_starts_anew_when_the_stress_comes_back():
    scene = micro(unloaded_fraction=0.05, unloaded_strain=1e-3, max_strain=0.05, post_failure_strain=10)
    scene.failed, scene.peak, scene.peak_strain, scene.unloaded_from = True, 100.0, 0.01, None
    for strain, sigma, begun in [(0.011, 50.0, None), (0.012, 1.0, 0.012), (0.0125, 4.9, 0.012),
                                 (0.013, 6.0, None), (0.014, 0.0, 0.014)]:
        scene.strain, scene.sigma = strain, sigma
        scene._track_unloaded()
        assert scene.unloaded_from == begun
    scene.strain = 0.0149
    assert scene.end_reason() is None
    scene.strain = 0.0151
    assert scene.end_reason() == "unloaded"
    scene.failed, scene.unloaded_from, scene.strain = False, None, 0.01  # before failure: never
    scene.sigma = 0.0
    scene._track_unloaded()
    assert scene.unloaded_from is None and scene.end_reason() is None


def test_resume_continues_identically(tmp_path, monkeypatch):
    """A run interrupted after a checkpoint and resumed gives the same series as an
    uninterrupted run (CPU: bit for bit)."""
    full = tmp_path / "full"
    run_scene(micro(), full, progress=False)
    cut = tmp_path / "cut"
    scene = micro(checkpoint_every_s=1e-9)
    calls = {"n": 0}
    original = BrazilianScene.measure

    def interrupted(self):
        calls["n"] += 1
        if calls["n"] == 15:
            raise KeyboardInterrupt("simulated crash")
        return original(self)

    monkeypatch.setattr(BrazilianScene, "measure", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_scene(scene, cut, progress=False)
    monkeypatch.setattr(BrazilianScene, "measure", original)
    assert not (cut / "summary.json").exists()
    assert resume_run(cut, progress=False) == 0
    a = np.loadtxt(full / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True)
    from gouge_warp.io.checkpoint import latest_checkpoint, load_checkpoint

    ca, cb = (load_checkpoint(latest_checkpoint(p)) for p in (full, cut))
    for name in ("body_q", "body_qd", "slot_tangential", "bond_intact"):
        assert np.array_equal(ca["state"][name], cb["state"][name]), name
    sa, sb = (json.loads((p / "summary.json").read_text()) for p in (full, cut))
    assert sa["diametral_strength_pa"] == sb["diametral_strength_pa"]


def test_wall_time_limit_stops_cleanly_and_resume_finishes(tmp_path):
    """max_wall_time_s ends an invocation with a checkpoint and no summary; resuming (twice, the
    limit changed on the command line the second time) finishes the same series as one run."""
    full = tmp_path / "full"
    run_scene(micro(), full, progress=False)
    cut = tmp_path / "cut"
    stopped = run_scene(micro(max_wall_time_s=1e-6), cut, progress=False)  # stops after the first record
    assert stopped["stopped"] is True and stopped["run_segments"] == 1
    assert not (cut / "summary.json").exists()
    assert list((cut / "checkpoints").glob("*")), "the stop must leave a checkpoint"
    assert "gouge-warp resume" in (cut / "run.log").read_text()
    assert resume_run(cut, progress=False) == 0  # the saved limit applies again: one more record
    assert not (cut / "summary.json").exists()
    assert resume_run(cut, progress=False, overrides={"max_wall_time_s": None}) == 0
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["run_segments"] == 3
    a = np.loadtxt(full / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1)
    assert np.array_equal(a, b, equal_nan=True)


def _jittered_add_body(monkeypatch, scale):
    """As if this machine's numpy regenerated the sample with other last bits: every dynamic
    polygon moves by ``scale`` of its size."""
    from gouge_warp.model import ModelBuilder

    original = ModelBuilder.add_body

    def add_body(self, vertices, *a, **kw):
        v = np.asarray(vertices, np.float64)
        return original(self, v + scale * np.ptp(v, axis=0).max() * np.cos(np.arange(v.size)).reshape(v.shape),
                        *a, **kw)

    monkeypatch.setattr(ModelBuilder, "add_body", add_body)


def test_resume_on_a_machine_that_regenerates_the_sample_differently(tmp_path, monkeypatch):
    """A checkpoint stores the polygons its model was built from; a resume where the sample
    regenerates with other last bits (another numpy: 2.8e-10 m on a 60 um disc was seen) builds
    from the stored ones and continues exactly as the uninterrupted run, as it does where the
    sample regenerates farther away."""
    full = tmp_path / "full"
    run_scene(micro(), full, progress=False)
    cut = tmp_path / "cut"
    run_scene(micro(max_wall_time_s=1e-6), cut, progress=False)
    with monkeypatch.context() as m:
        _jittered_add_body(m, 1e-11)
        assert resume_run(cut, progress=False, overrides={"max_wall_time_s": None}) == 0
    a = np.loadtxt(full / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1)
    assert np.array_equal(a, b, equal_nan=True)

    # A sample that regenerates micrometres away (the 70-grain shear sample does on this machine):
    # the run still goes on with its own polygons, exactly, and the log says how far they were.
    other = tmp_path / "other"
    run_scene(micro(max_wall_time_s=1e-6), other, progress=False)
    with monkeypatch.context() as m:
        _jittered_add_body(m, 1e-3)
        assert resume_run(other, progress=False, overrides={"max_wall_time_s": None}) == 0
    assert "regenerates the sample up to" in (other / "run.log").read_text()
    b = np.loadtxt(other / "series.csv", delimiter=",", skiprows=1)
    assert np.array_equal(a, b, equal_nan=True)


def _without_stored_polygons(monkeypatch):
    """As if the checkpoint predated those that carry their model (2026-12-17): no polygons and
    no bond segments, lengths or positions in its packing."""
    from gouge_warp.io import checkpoint

    original = checkpoint.load_checkpoint

    def load(path):
        ckpt = original(path)
        drop = ("input_vertices", "input_vertex_start", "bond_segment", "bond_lc", "bond_xi0")
        return ckpt | {"packing": {k: v for k, v in ckpt["packing"].items() if k not in drop}}

    monkeypatch.setattr(checkpoint, "load_checkpoint", load)


def test_an_old_checkpoint_resumes_from_its_run_files_model_where_the_sample_differs(tmp_path, monkeypatch):
    """A checkpoint without polygons, on a machine whose sample differs by far more than
    round-off (as the 70-grain shear reference's does here: 6.8 um): its model's tables in run.h5,
    which hash to the checkpoint's fingerprint, give the polygons. The rebuilt model equals them
    up to round-off (its nodes come back through centroids), so the run goes on as a resume on
    another device would: the same series to 1e-9 here. A run.h5 whose tables are not the
    checkpoint's gives nothing, and the resume is refused as before."""
    import h5py

    full = tmp_path / "full"
    run_scene(micro(), full, progress=False)
    cut = tmp_path / "cut"
    run_scene(micro(max_wall_time_s=1e-6), cut, progress=False)
    other = tmp_path / "other"
    run_scene(micro(max_wall_time_s=1e-6), other, progress=False)
    with monkeypatch.context() as m:
        _without_stored_polygons(m)
        _jittered_add_body(m, 1e-3)
        assert resume_run(cut, progress=False, overrides={"max_wall_time_s": None}) == 0
        with h5py.File(other / "run.h5", "r+") as f:
            f["model/node_local"][0, 0] += 1e-12  # not the checkpoint's model any more
        with pytest.raises(ValueError, match=r"was written for a different model .*n_bonds: 336 in the checkpoint"):
            resume_run(other, progress=False, overrides={"max_wall_time_s": None})
    assert "the polygons of 34 of 36 bodies taken from the run file's model tables" in (cut / "run.log").read_text()
    a = np.loadtxt(full / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1)
    assert a.shape == b.shape
    assert np.allclose(a, b, rtol=1e-9, atol=0, equal_nan=True)


def test_a_damaged_series_csv_is_rebuilt_from_run_h5_on_resume(tmp_path):
    """A series.csv with a block of NUL bytes where rows were (the shear reference's copy from
    the GPU machine had 2036 of them, eleven rows lost): a resume rebuilds the rows it keeps from
    run.h5's observables, says so in run.log, and ends with the uninterrupted run's file to
    the byte. A torn file that run.h5 cannot stand in for is refused, naming the damage."""
    from gouge_warp.scenarios.run_folder import DamagedSeriesError, read_series_rows

    full = tmp_path / "full"
    run_scene(micro(), full, progress=False)
    cut = tmp_path / "cut"
    run_scene(micro(max_wall_time_s=1e-6), cut, progress=False)
    path = cut / "series.csv"
    data = bytearray(path.read_bytes())
    start = data.index(b"\n") + 1  # the first row, the one the checkpoint keeps
    data[start:start + 20] = b"\0" * 20
    path.write_bytes(bytes(data))
    assert resume_run(cut, progress=False, overrides={"max_wall_time_s": None}) == 0
    assert "20 NUL bytes from byte" in (cut / "run.log").read_text()
    assert path.read_bytes() == (full / "series.csv").read_bytes()

    columns = path.read_text().splitlines()[0].split(",")
    torn = tmp_path / "torn.csv"
    torn.write_text(path.read_text().splitlines()[0] + "\n1,2\n")
    with pytest.raises(DamagedSeriesError, match="wrong number of fields"):
        read_series_rows(torn, columns, 1)
    torn.write_text("\n".join(path.read_text().splitlines()[:2]) + "\n")  # the header and one row
    with pytest.raises(DamagedSeriesError, match="1 rows, the checkpoint needs 3"):
        read_series_rows(torn, columns, 3)


def test_bad_input_resume_refuses_physics_overrides(tmp_path):
    cut = tmp_path / "cut"
    run_scene(micro(max_wall_time_s=1e-6), cut, progress=False)
    with pytest.raises(ValueError, match="resume can change only max_wall_time_s"):
        resume_run(cut, progress=False, overrides={"k_n": 1e15})


def test_resume_may_move_the_run_to_another_device(tmp_path, device):
    import warp as wp

    if not wp.is_cpu_available():  # (the staged Warp of the GPU machine has no CPU compiler)
        pytest.skip("this Warp has no CPU backend (LLVM not loaded): the run cannot start on the CPU")
    cut = tmp_path / "cut"
    run_scene(micro(max_wall_time_s=1e-6, device="cpu"), cut, progress=False)
    assert resume_run(cut, progress=False, overrides={"device": device, "max_wall_time_s": None}) == 0
    assert json.loads((cut / "summary.json").read_text())["device"].startswith(device.split(":")[0])


def test_vtk_off_writes_hdf5_snapshots_only(tmp_path):
    import h5py

    out = tmp_path / "run"
    run_scene(micro(vtk=False), out, progress=False)
    assert not (out / "snapshots.pvd").exists() and not (out / "vtk").exists()
    with h5py.File(out / "run.h5", "r") as f:
        assert f["particles/bodies/position/value"].shape[0] >= 2


def test_resume_of_finished_run_is_a_noop(tmp_path, capsys):
    out = tmp_path / "run"
    run_scene(micro(), out, progress=False)
    before = (out / "series.csv").read_text()
    assert resume_run(out, progress=False) == 0
    assert "already finished" in capsys.readouterr().out
    assert (out / "series.csv").read_text() == before


MICRO_STUDY = '''scene = "oedometer"
preset = "small"
title = "micro"
plot = { x = "c_bond", strains = [0.005, 0.01] }
[base]
snapshot_every = 0
vtk = false
n_grains = 2
box_size = 40e-6
grain_diameter = 18e-6
max_strain = 0.01
wall_velocity = 2.0
approach_velocity = 2.0
map_strains = "0.01"
[vary]
c_bond = [100e6, 300e6]
[tie]
t_bond = "c_bond"
'''


def test_oedometer_sweep_table_and_plots(tmp_path):
    """A two-case study of the oedometer: the table has one row per case with the stress at the
    fixed strains, and the fixed-strain and curve figures exist."""
    from gouge_warp.scenarios.sweep import run_sweep

    study = tmp_path / "study.toml"
    study.write_text(MICRO_STUDY)
    table = run_sweep(study, tmp_path / "out", device="cpu", quiet=True)
    import csv

    rows = list(csv.DictReader(open(table)))
    assert [float(r["c_bond"]) for r in rows] == [100e6, 300e6]
    assert all(r["zero_load_confirmed"] == "True" for r in rows)
    assert all(float(r["final_strain"]) >= 0.01 for r in rows)
    for name in ("study.png", "study_strains.png", "study_curves.png", "study_strains.csv"):
        assert (tmp_path / "out" / name).exists(), name
    fixed = list(csv.DictReader(open(tmp_path / "out" / "study_strains.csv")))
    assert len(fixed) == 2 and all(float(r["stress_at_0.005_pa"]) > 0 for r in fixed)
    # merged elsewhere (`gouge-warp merge`), the figures read the cases in the sweep's folder
    from gouge_warp.scenarios.sweep_merge import merge

    merge(study, [tmp_path / "out"], tmp_path / "merged")
    for name in ("summary.csv", "study_strains.csv", "study_curves.png"):
        assert (tmp_path / "merged" / name).read_bytes() == (tmp_path / "out" / name).read_bytes(), name


def test_a_failed_sweep_case_is_recorded_and_the_others_run(tmp_path, monkeypatch):
    """One case blows up: its row says so, the other case runs and is plotted, the sweep's exit
    status is 1; run again, only the failed case is rerun."""
    from gouge_warp.cli import main
    from gouge_warp.scenarios.oedometer import OedometerScene
    from gouge_warp.scenarios.sweep import run_sweep

    study = tmp_path / "study.toml"
    study.write_text(MICRO_STUDY)
    original = OedometerScene.measure

    def failing(self):
        if self.config["c_bond"] == 100e6 and self.steps > 2000:
            raise RuntimeError("simulated blow-up")
        return original(self)

    monkeypatch.setattr(OedometerScene, "measure", failing)
    out = tmp_path / "out"
    # --workers 0: in this process, where the monkeypatch applies
    assert main(["sweep", str(study), "--out", str(out), "--device", "cpu", "--quiet", "--workers", "0"]) == 1
    import csv

    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["failed", "ok"]
    assert "RuntimeError: simulated blow-up" in rows[0]["error"]
    assert (out / rows[0]["case"] / "run.log").exists() and (out / "study_strains.png").exists()
    ok_summary = out / rows[1]["case"] / "summary.json"
    before = ok_summary.stat().st_mtime_ns
    # --collect-only runs nothing: the failed case is listed as not run, the finished one kept
    monkeypatch.setattr(OedometerScene, "measure", original)
    assert main(["sweep", str(study), "--out", str(out), "--device", "cpu", "--quiet", "--collect-only"]) == 1
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["not run", "ok"]
    assert not (out / rows[0]["case"] / "summary.json").exists()
    assert ok_summary.stat().st_mtime_ns == before
    run_sweep(study, out, device="cpu", quiet=True)
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert ok_summary.stat().st_mtime_ns == before


def test_stiff_oedometer_case_runs_past_the_strain_where_it_tripped_the_overlap_guard(tmp_path):
    """Regression (conservative-law issue): the small oedometer at k_n = k_t = k_bond = 8e15 Pa/m
    stopped on the overlap guard at 1.2 % strain, at the same simulated time whatever dt, with
    the law of 3d20b56 (0.88 um overlap of subgrain 96). With the conservative law it loads past
    that strain without a guard trip. The cause, a blunt corner whose two nodes counted only the
    short edge between them as contact length while its long sides ran into the wall too, is
    removed at its root by the wedge penalty (docs/model.md, "The half a length leaves out");
    the blunt-corner tests of tests/test_law_conservative.py check that against its analytical
    force and energy. This run is the end-to-end check that the scene still loads."""
    from gouge_warp.scenarios.oedometer import OedometerScene

    cfg = OedometerScene.configure("small", None, dict(device="cpu", k_n=8e15, k_t=8e15, k_bond=8e15,
                                                       max_strain=0.015, map_strains="", snapshot_every=0,
                                                       vtk=False))
    summary = run_scene(OedometerScene(cfg), tmp_path / "stiff", progress=False)
    assert summary["zero_load_confirmed"] and summary["final_strain"] >= 0.015
    assert summary["final_stress_pa"] > 0


def _skip_if_only_the_packages_moved_the_sample(run, ckpt):
    """The sample is regenerated from the seed on resume; other numpy/scipy/shapely versions can
    move its coordinates by round-off-like amounts (seen: 2.8e-10 m with numpy 2.4.6, scipy
    1.17.1, shapely 2.2.0), and the fingerprint then rightly refuses the checkpoint. That is not
    what this test is about (the scene's persisted attributes): skip, saying so, when the
    topology is the same and the coordinates agree to 1e-5 relative; fail otherwise."""
    import json

    import scipy
    import shapely

    from gouge_warp.config import resolve
    from gouge_warp.scenarios import scene_class
    from gouge_warp.scenarios.runner import Runner

    saved = json.loads((run / "config.json").read_text())
    cls = scene_class(saved["scene"])
    names = {p.name for p in cls.params()}
    cfg = resolve(cls.params(), {k: v for k, v in saved.items() if k in names}, None, {"device": "cpu"})
    cfg["preset"] = saved.get("preset")
    r = Runner(cls(cfg))
    r.build()
    model = r.scene.model
    names_of = {"body_position0": "q0"}
    for key, theirs in ckpt["packing"].items():
        mine = np.asarray(model.table(names_of.get(key, key)))
        theirs = np.asarray(theirs)
        if mine.shape != theirs.shape:
            return
        if theirs.dtype.kind in "iub" and not np.array_equal(mine, theirs):
            return
        scale = max(float(np.abs(theirs).max()), 1e-12)  # (gaps of ~0 m: round-off against a pm floor)
        if theirs.dtype.kind == "f" and float(np.abs(mine - theirs).max()) > 1e-5 * scale:
            return
    pytest.skip(f"the regenerated sample differs from the committed checkpoint's by round-off only (numpy "
                f"{np.__version__}, scipy {scipy.__version__}, shapely {shapely.__version__}): the packages, not "
                f"the scene code")


def test_the_overlap_guard_stops_a_run_and_changes_no_step_it_lets_through(tmp_path):
    """overlap_fraction sets the guard, the penetration limit (1.5 x) and the grid's boxes and cell
    size, but no force: a run with the guard doubled takes the same steps, bit for bit on the
    CPU, on another grid. (The H100's oedometer reference stopped on the default guard at 4.2 %,
    2026-12-22; its rerun with 0.4 is the same physics up to that point.)"""
    runs = {}
    for guard in (0.2, 0.4):
        scene = _micro_oedometer(overlap_fraction=guard)
        runs[guard] = (run_scene(scene, tmp_path / f"g{guard}", progress=False), scene.model.n_cells)
    (a, cells_a), (b, cells_b) = runs[0.2], runs[0.4]
    assert cells_a != cells_b  # another grid
    assert (tmp_path / "g0.2" / "series.csv").read_text() == (tmp_path / "g0.4" / "series.csv").read_text()
    assert {k: v for k, v in a.items() if k != "wall_time_s"} == {k: v for k, v in b.items() if k != "wall_time_s"}


def _micro_oedometer(**kw):
    from gouge_warp.scenarios.oedometer import OedometerScene

    micro = dict(snapshot_every=0, vtk=False, n_grains=2, box_size=40e-6, grain_diameter=18e-6, max_strain=0.01,
                 wall_velocity=2.0, approach_velocity=2.0, map_strains="0.01", device="cpu")
    return OedometerScene(OedometerScene.configure("small", None, micro | kw))


def test_a_run_resumed_with_another_overlap_guard_goes_on_as_if_it_had_it_from_the_start(tmp_path):
    """`gouge-warp resume DIR --set overlap_fraction=0.4`: the grid is sized for the new guard and
    built afresh at the first step; the run goes on bit for bit as one made with that guard (on the
    CPU), config.json keeps the new guard for later resumes, and run.log says where it changed."""
    full = tmp_path / "full"
    run_scene(_micro_oedometer(overlap_fraction=0.4), full, progress=False)
    cut = tmp_path / "cut"
    stopped = run_scene(_micro_oedometer(max_wall_time_s=1e-6), cut, progress=False)  # the default guard, 0.2
    assert stopped["stopped"] is True
    assert resume_run(cut, progress=False, overrides={"overlap_fraction": 0.4, "max_wall_time_s": None}) == 0
    assert (full / "series.csv").read_text() == (cut / "series.csv").read_text()
    sa, sb = (json.loads((p / "summary.json").read_text()) for p in (full, cut))
    assert {k: sa[k] for k in sa if k not in ("wall_time_s", "run_segments")} == \
        {k: sb[k] for k in sb if k not in ("wall_time_s", "run_segments")}
    assert json.loads((cut / "config.json").read_text())["overlap_fraction"] == 0.4
    assert "overlap guard changed on resume: overlap_fraction 0.2 -> 0.4" in (cut / "run.log").read_text()


def test_the_committed_oedometer_reference_checkpoint_still_resumes(tmp_path):
    """docs/results/oedometer-reference-cpu (a partial CPU reference run, first written before the
    Runner, continued since) resumes with the current scene code from its newest checkpoint: the
    scene's persisted attributes kept their names and meaning."""
    import shutil
    from pathlib import Path

    from gouge_warp.io.checkpoint import latest_checkpoint, load_checkpoint

    src = Path(__file__).resolve().parents[1] / "docs" / "results" / "oedometer-reference-cpu"
    run = tmp_path / "oed"
    shutil.copytree(src, run, ignore=shutil.ignore_patterns("*.tmp*"))
    ckpt = load_checkpoint(latest_checkpoint(run))
    step, rows_kept = int(ckpt["step"]), int(ckpt["extra"]["series_rows"])
    steps_done = int(ckpt["extra"]["steps"])  # max_steps counts the scene's steps, all segments
    from gouge_warp.io.checkpoint import CheckpointMismatchError

    try:
        assert resume_run(run, progress=False, overrides={"max_steps": steps_done + 40, "device": "cpu"}) == 0
    except CheckpointMismatchError:
        _skip_if_only_the_packages_moved_the_sample(run, ckpt)
        raise
    log = (run / "run.log").read_text()
    assert f"resumed from ckpt_{step:09d}.h5 at step {step}" in log and "stopped at the step limit" in log
    assert len((run / "series.csv").read_text().splitlines()) == 1 + rows_kept + 1  # header, kept, one more


def test_the_registry_imports_every_scene_and_fails_loudly(monkeypatch):
    import importlib
    import sys

    import gouge_warp.scenarios as scenarios

    assert sorted(scenarios.registry()) == ["brazilian", "oedometer", "shear"]
    monkeypatch.setitem(sys.modules, "gouge_warp.scenarios.shear", None)  # an import that fails
    with pytest.raises(ImportError):
        importlib.reload(scenarios)
    monkeypatch.undo()
    importlib.reload(scenarios)
    with pytest.raises(ValueError, match=r"unknown scene 'shaer' \(choose from brazilian, oedometer, shear\)"):
        scenarios.scene_class("shaer")


def test_shared_helpers_number_list_and_to_jsonable():
    from gouge_warp.jsonable import to_jsonable
    from gouge_warp.scenarios.building import number_list

    assert number_list("0.5e-3, 0,1.5e-3", "map_displacements") == [0.0, 0.5e-3, 1.5e-3]
    assert number_list("", "map_strains") == []
    with pytest.raises(ValueError, match=r"map_strains must be comma-separated numbers, got '0.02;0.04'"):
        number_list("0.02;0.04", "map_strains")
    value = to_jsonable({"a": np.float64("nan"), 2: (np.int32(3), np.arange(2)), "c": {"d": float("inf")}})
    assert value == {"a": None, "2": [3, [0, 1]], "c": {"d": None}}
    assert json.dumps(value, allow_nan=False)  # standard JSON


@pytest.mark.parametrize("batch", [None, 2])
def test_a_sweep_on_a_two_worker_dask_cluster_reports_a_failing_case_and_resumes(tmp_path, capsys, batch):
    """Two cases on a local 2-worker Dask cluster: one blows up on its own (a contact stiffness far
    too soft for the loading: the overlap guard), the other finishes; the table (CSV and HDF5) says
    which; run again, the finished case is skipped by its configuration key and only the failed
    one runs. With batch = 2 both cases are the worlds of one batch on one worker: the failing
    world fails alone and the other still finishes."""
    import csv

    import h5py

    from gouge_warp.scenarios.sweep import run_sweep

    study = tmp_path / "study.toml"
    study.write_text(MICRO_STUDY.replace("[vary]\nc_bond = [100e6, 300e6]", "[vary]\nk_n = [1e11, 2e15]")
                     .replace('t_bond = "c_bond"', 'k_t = "k_n"\nk_bond = "k_n"').replace('x = "c_bond"', 'x = "k_n"'))
    out = tmp_path / "out"
    table = run_sweep(study, out, device="cpu", quiet=True, workers=2, batch=batch)
    rows = list(csv.DictReader(open(table)))
    assert [r["status"] for r in rows] == ["failed", "ok"]
    assert "InstabilityError" in rows[0]["error"] and "overlap" in rows[0]["error"]
    with h5py.File(out / "summary.h5") as f:
        assert [s.decode() for s in f["status"][()]] == ["failed", "ok"]
        assert list(f["k_n"][()]) == [1e11, 2e15]
    finished = out / rows[1]["case"] / "summary.json"
    stamp = finished.stat().st_mtime_ns
    capsys.readouterr()
    run_sweep(study, out, device="cpu", quiet=True, workers=2, batch=batch)
    assert "1 of 2 cases already finished; running 1" in capsys.readouterr().out
    assert finished.stat().st_mtime_ns == stamp  # not run again



MICRO_BRAZILIAN_STUDY = '''scene = "brazilian"
preset = "quick"
title = "micro discs"
plot = { x = "seed", y = ["diametral_strength_pa"] }
[base]
disc_diameter = 60e-6
subgrain_size = 10e-6
platen_velocity = 1.0
max_strain = 0.004
record_strain = 1e-4
snapshot_every = 0
vtk = false
LIMIT
[vary]
seed = [0, 1]
'''


@pytest.mark.parametrize("batch", [None, 2])
def test_a_sweep_whose_cases_stop_at_their_wall_time_limit_resumes_them(tmp_path, capsys, batch):
    """A study whose base sets max_wall_time_s (a sweep on time-limited batch jobs): every case
    stops at its limit; the table says "stopped" (it used to end in a FileNotFoundError for the
    missing summary.json, with no table) and the exit code is 1. Run again without the limit
    (run control is not part of a case's key), each case resumes from its checkpoint and ends
    exactly as in a sweep that never stopped, one by one and batched alike."""
    import csv
    import shutil

    from gouge_warp.cli import main
    from gouge_warp.scenarios.run_status import describe_sweep, format_sweep_status

    cut = tmp_path / "cut.toml"
    cut.write_text(MICRO_BRAZILIAN_STUDY.replace("LIMIT", "max_wall_time_s = 1e-6"))
    whole = tmp_path / "whole.toml"
    whole.write_text(MICRO_BRAZILIAN_STUDY.replace("LIMIT", ""))
    out = tmp_path / "out"
    argv = ["--device", "cpu", "--quiet", "--workers", "0"] + ([] if batch is None else ["--batch", str(batch)])
    assert main(["sweep", str(cut), "--out", str(out)] + argv) == 1
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [r["status"] for r in rows] == ["stopped", "stopped"]
    assert "run the sweep again to resume it" in rows[0]["error"]
    assert "2 of 2 cases stopped at a limit" in capsys.readouterr().out
    status = describe_sweep(out)
    assert status["planned_known"] and status["n_cases"] == 2 and status["counts"] == {"stopped": 2}
    assert "running the same sweep again resumes" in format_sweep_status(status)
    assert main(["sweep", str(whole), "--out", str(out)] + argv) == 0
    assert "running 2 (2 resumed)" in capsys.readouterr().out
    assert all("resumed from" in (out / r["case"] / "run.log").read_text() for r in rows)
    resumed = list(csv.DictReader(open(out / "summary.csv")))
    assert main(["sweep", str(whole), "--out", str(tmp_path / "straight")] + argv) == 0
    straight = list(csv.DictReader(open(tmp_path / "straight" / "summary.csv")))
    for a, b in zip(resumed, straight):
        assert a["status"] == b["status"] == "ok"
        assert a["diametral_strength_pa"] == b["diametral_strength_pa"]
        assert a["steps"] == b["steps"]
    assert describe_sweep(out)["counts"] == {"finished": 2}
    shutil.rmtree(out / rows[1]["case"])  # (as if the sweep had not got to it yet)
    assert describe_sweep(out)["counts"] == {"finished": 1, "not started": 1}
    assert main(["status", str(out)]) == 0
    assert "brazilian sweep of 2 cases\n  finished 1, not started 1" in capsys.readouterr().out


def test_a_sweep_never_deletes_a_case_folder_another_process_is_writing(tmp_path):
    """A case folder held by a live run (another sweep of the same study, or a resume by hand)
    is neither deleted nor run: its case fails, naming the holder; the folder is untouched."""
    import csv
    import subprocess
    import sys

    from gouge_warp.scenarios.sweep import run_sweep

    study = tmp_path / "study.toml"
    study.write_text(MICRO_BRAZILIAN_STUDY.replace("LIMIT", "").replace("seed = [0, 1]", "seed = [0]"))
    case = tmp_path / "out" / "case_000_seed=0"
    case.mkdir(parents=True)
    (case / "marker").write_text("someone else's run")
    holder = subprocess.Popen([sys.executable, "-c", (
        "import time; from gouge_warp.scenarios.run_folder import RunFolder; "
        f"f = RunFolder({str(case)!r}); f.lock(); print('held', flush=True); time.sleep(60)")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        run_sweep(study, tmp_path / "out", device="cpu", quiet=True, workers=0)
    finally:
        holder.kill()
        holder.wait()
    rows = list(csv.DictReader(open(tmp_path / "out" / "summary.csv")))
    assert rows[0]["status"] == "failed" and "RunFolderBusyError" in rows[0]["error"]
    assert (case / "marker").read_text() == "someone else's run"


def test_two_local_sweep_clusters_at_once_share_no_port():
    """Two sweeps on one machine: each local cluster's scheduler HTTP server (it starts even
    without a dashboard) takes a free loopback port of its own, not 8787 for the first and a
    "Port 8787 is already in use" warning for the second."""
    import warnings

    from gouge_warp.scenarios.sweep import _local_cluster

    clusters = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            for _ in range(2):
                clusters.append(_local_cluster(1, gpus=False))
            ports = [cluster.scheduler_info["services"]["dashboard"] for cluster, _ in clusters]
            addresses = [cluster.scheduler_address for cluster, _ in clusters]
        finally:
            for cluster, client in clusters:
                client.close()
                cluster.close()
    assert not [w for w in caught if "already in use" in str(w.message)]
    assert ports[0] != ports[1]
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses)


@pytest.mark.parametrize("fraction", [None, 0.25])
def test_overlap_guard_fraction_is_a_parameter_with_the_scene_default(fraction):
    """overlap_fraction sets the guard (the Brazilian disc's own 0.4 when not given)."""
    from gouge_warp.scenarios.runner import Runner

    scene = micro(overlap_fraction=fraction)
    Runner(scene, progress=False).build()
    want = 0.4 if fraction is None else fraction
    assert scene.model.overlap_limit == pytest.approx(want * scene.model.median_size, rel=1e-12)


def test_cohort_runs_one_member_per_seed_and_reports_mean_and_spread(tmp_path):
    """`gouge-warp run brazilian --seeds 0..1`: a member folder per seed (the same runs as two
    single runs of those seeds) and cohort_stats with the mean and sample std of the members."""
    from gouge_warp.cli import main

    out = tmp_path / "cohort"
    args = ["run", "brazilian", "--seeds", "0..1", "--workers", "0", "--quiet", "--out", str(out)]
    for k, v in (MICRO | dict(max_strain=0.002)).items():
        args += ["--set", f"{k}={v}"]
    assert main(args) == 0
    members = [json.loads((out / f"case_00{i}_seed={i}" / "summary.json").read_text()) for i in (0, 1)]
    strength = np.array([m["diametral_strength_pa"] for m in members])
    assert strength[0] != strength[1]  # two realisations, not one run twice
    stats = json.loads((out / "cohort_stats.json").read_text())
    assert stats["members"] == [0, 1] and stats["failed"] == []
    s = stats["values"]["diametral_strength_pa"]
    assert s["mean"] == pytest.approx(strength.mean(), rel=1e-12)
    assert s["std"] == pytest.approx(strength.std(ddof=1), rel=1e-12)
    curves = np.genfromtxt(out / "cohort_curves.csv", delimiter=",", names=True)
    series = [np.genfromtxt(out / f"case_00{i}_seed={i}" / "series.csv", delimiter=",", names=True) for i in (0, 1)]
    at = [np.interp(curves["axial_strain"][-1], d["axial_strain"], d["sigma_eq"]) for d in series]
    assert curves["sigma_eq_mean"][-1] == pytest.approx(np.mean(at), rel=1e-9)
    assert curves["sigma_eq_sem"][-1] == pytest.approx(abs(at[0] - at[1]) / 2, rel=1e-9)
    assert (out / "cohort_curves.png").exists()
    single = run_scene(micro(max_strain=0.002, seed=1), tmp_path / "single", progress=False)
    assert single["diametral_strength_pa"] == members[1]["diametral_strength_pa"]


@pytest.mark.parametrize("text, message", [("3..1", "ranges"), ("a", "ranges"), ("0,0", "repeat"), ("-1", r"in \[0")])
def test_cohort_seeds_are_checked(text, message):
    from gouge_warp.scenarios.sweep import parse_seeds

    with pytest.raises(ValueError, match=message):
        parse_seeds(text)


def test_the_overlap_guard_names_the_resume_that_carries_a_run_past_it(tmp_path):
    """A run stopped on the guard is told how to go on: the message names the resume with a
    larger guard (a force chain resisted by its law is one of the causes it lists)."""
    from gouge_warp.errors import InstabilityError

    with pytest.raises(InstabilityError, match=r"overlap exceeded the limit.*resume RUN_DIR --set overlap_fraction="):
        run_scene(_micro_oedometer(k_n=1e11, k_t=1e11, k_bond=1e11), tmp_path / "soft", progress=False)
