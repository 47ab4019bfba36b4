"""The run file: H5MD-style layout, units, series rules, snapshots, events and resume truncation."""

import json

import h5py
import numpy as np
import pytest
from test_io_checkpoint import bonded_scene

from gouge_warp.damage import DamageCounter
from gouge_warp.io.hdf5 import RunFile, read_series

CONFIG = {"scene": "test", "seed": 7, "law": {"k_n": 1e15, "mu_p": 0.5}, "dt_safety": 0.3, "steps": [1, 2],
          "device": None}


def _record(path, n_samples=4, steps_per_sample=25):
    model, sim, state, control = bonded_scene("cpu")
    with RunFile(path, CONFIG, flush_every=3) as rf:
        for _ in range(n_samples):
            sim.run(state, control, steps_per_sample)
            top = state.body_f_last.numpy()[-1]
            rf.append_series({"wall_force_y": (float(top[1]), "N/m"),
                              "damage": (DamageCounter(model).sample(state), "1")}, step=state.step, time=state.time)
            rf.write_snapshot(model, state)
            rf.write_events(state.breakage_events(), model, dt=sim.dt)
    return model, sim, state


def test_layout_and_units(tmp_path):
    path = tmp_path / "run.h5"
    model, sim, state = _record(path)
    with h5py.File(path, "r") as f:
        assert list(f["h5md"].attrs["version"]) == [1, 1]
        assert f["h5md/creator"].attrs["name"] == "gouge-warp"
        assert json.loads(f["parameters"].attrs["config_json"]) == CONFIG
        assert f["parameters/law"].attrs["k_n"] == 1e15 and f["parameters"].attrs["seed"] == 7
        for name, unit in (("wall_force_y", "N/m"), ("damage", "1")):
            g = f["observables"][name]
            assert g["value"].attrs["unit"] == unit and g["time"].attrs["unit"] == "s"
            assert list(g["step"][:]) == [25, 50, 75, 100]
            assert g["value"].maxshape == (None,)
        bodies = f["particles/bodies"]
        units = {"position": "m", "angle": "rad", "velocity": "m/s", "angular_velocity": "rad/s", "damage": "1",
                 "stress": "Pa", "stress_mean": "Pa", "stress_shear": "Pa"}
        for name, unit in units.items():
            assert bodies[name]["value"].attrs["unit"] == unit, name
            assert bodies[name]["value"].shape[:2] == (4, model.n_bodies)
        assert bodies["position"]["value"].shape == (4, model.n_bodies, 2)
        assert np.array_equal(bodies["position"]["value"][-1], state.body_q.numpy()[:, :2])
        assert bodies["box"].attrs["dimension"] == 2
        assert f["connectivity/bond_intact/value"].shape == (4, model.n_bonds)
        assert np.array_equal(f["connectivity/bond_intact/value"][-1], state.bond_intact.numpy()[: model.n_bonds])
        assert f["connectivity/bonds"].shape == (model.n_bonds, 2)
        assert f["model/node_local"].attrs["unit"] == "m" and f["model/body_mass"].attrs["unit"] == "kg/m"
        ev = f["events/breakage"]
        log = state.breakage_events()
        assert np.array_equal(ev["bond"][:], log["bond"]) and np.array_equal(ev["step"][:], log["step"])
        assert np.allclose(ev["time"][:], (log["step"] + 1) * sim.dt) and ev["time"].attrs["unit"] == "s"
        assert np.array_equal(ev["body_a"][:], model.bond_body_a_np[log["bond"]])
    assert len(log["bond"]) > 0
    series = read_series(path)
    assert series["wall_force_y"]["unit"] == "N/m" and len(series["damage"]["value"]) == 4


def test_series_rules(tmp_path):
    with RunFile(tmp_path / "r.h5", {}) as rf:
        with pytest.raises(ValueError, match="unit"):
            rf.append_series({"x": 1.0}, step=0, time=0.0)
        rf.append_series({"x": (1.0, "m")}, step=0, time=0.0)
        rf.append_series({"x": 2.0}, step=10, time=1.0)  # unit known from the first sample
        rf.append_series({"x": 3.0}, step=10, time=1.0)  # same step: replaces
        with pytest.raises(ValueError, match="differs"):
            rf.append_series({"x": (1.0, "s")}, step=20, time=2.0)
        rf.flush()
        rf.append_series({"x": 4.0}, step=10, time=1.0)  # replaces a row already on disk
        rf.flush()
        with pytest.raises(ValueError, match="earlier"):
            rf.append_series({"x": 5.0}, step=5, time=0.5)
    s = read_series(tmp_path / "r.h5")["x"]
    assert list(s["step"]) == [0, 10] and list(s["value"]) == [1.0, 4.0]
    with pytest.raises(FileExistsError):
        RunFile(tmp_path / "r.h5", {})


def test_reopen_drops_what_came_after_the_checkpoint(tmp_path):
    path = tmp_path / "run.h5"
    _record(path, n_samples=4, steps_per_sample=25)
    with h5py.File(path, "r") as f:
        n_events_before_25 = int((f["events/breakage/step"][:] < 25).sum())
        n_events = f["events/breakage/bond"].shape[0]
    assert n_events > n_events_before_25 > 0  # bonds broke before and after step 25
    rf = RunFile.reopen(path, step=25)
    rf.append_series({"damage": 0.5}, step=50, time=1.0)
    rf.close()
    with h5py.File(path, "r") as f:
        assert list(f["observables/damage/step"][:]) == [25, 50]
        assert f["observables/damage/value"][-1] == 0.5
        assert list(f["observables/wall_force_y/step"][:]) == [25]
        assert list(f["particles/bodies/position/step"][:]) == [25]
        assert f["particles/bodies/position/value"].shape[0] == 1
        assert f["connectivity/bond_intact/value"].shape[0] == 1
        assert f["events/breakage/bond"].shape[0] == n_events_before_25
        assert f["events/breakage/time"].shape[0] == n_events_before_25


def test_reopen_of_a_file_another_process_writes_says_so(tmp_path):
    """A resume while the run is still writing its file (a run that outlived the call that
    started it) must say that, not that the run was killed mid-write."""
    import subprocess
    import sys

    path = tmp_path / "run.h5"
    _record(path, n_samples=2, steps_per_sample=25)
    holder = subprocess.Popen([sys.executable, "-c", "import h5py, sys, time; f = h5py.File(sys.argv[1], 'a'); "
                               "print('open', flush=True); time.sleep(60)", str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "open"
        with pytest.raises(OSError, match="open for writing in another process"):
            RunFile.reopen(path, step=25)
    finally:
        holder.kill()
        holder.wait()
    RunFile.reopen(path, step=25).close()  # free again: it opens


def test_model_without_bonds(tmp_path):
    from scenes import make, random_packing

    model, sim, state, control = make(random_packing(2, 20e-6, box=True), "cpu")
    sim.run(state, control, 10)
    with RunFile(tmp_path / "r.h5", {}) as rf:
        assert rf.write_snapshot(model, state) == 0
        assert rf.write_events(state.breakage_events(), model) == 0
    with h5py.File(tmp_path / "r.h5", "r") as f:
        assert np.isnan(f["particles/bodies/damage/value"][0]).all()
        assert f["connectivity/bonds"].shape == (0, 2) and "bond_intact" not in f["connectivity"]
