"""Checkpoints: exact restart, model fingerprint, corrupt and interrupted files, retention."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest
from scenes import ngon, rect

from gouge_warp.io import checkpoint as ck
from gouge_warp.io.atomic import TMP_PREFIX, remove_stale_temporaries
from gouge_warp.laws import ContactLaw
from gouge_warp.model import ModelBuilder
from gouge_warp.simulator import Simulator
from gouge_warp.state import HISTORY_FIELDS

A = 20e-6


def bonded_scene(device, t_bond=5e6, hex_speed=20.0):
    """A 2 x 2 bonded block hit by a fast hexagon, between a fixed floor and a servo ceiling.

    Within 200 steps bonds break, contacts open and close and the servo wall moves: every kind
    of history a step reads changes.
    """
    b = ModelBuilder()
    for y in (-A / 2, A / 2):
        for x in (-A / 2, A / 2):
            b.add_body(rect(x, y, A, A), grain=0)
    b.add_bonds([(0, 1), (2, 3), (0, 2), (1, 3)])
    b.add_body(ngon(0.3 * A, 1.5 * A + 1e-7, 0.5 * A, 6, np.pi / 6), velocity=(0.0, -hex_speed), grain=1)
    b.add_wall(rect(0, -1.5 * A, 6 * A, A), name="floor")
    top = b.add_wall(rect(0, 2.55 * A, 6 * A, A), motion="servo", name="ceiling")
    law = ContactLaw(k_n=1e15, k_t=1e15, mu_p=0.5, gamma=0.2, k_bond=1e15, t_bond=t_bond, c_bond=t_bond,
                     gap_ini=1e-10)
    model = b.finalize(law, device=device)
    sim = Simulator(model, dt_safety=0.3, check_interval=50)
    state, control = model.state(), model.control()
    control.set_servo(top, force_y=-2.0, mass=1e-6)
    return model, sim, state, control


def _run_with_drive_change(sim, state, control, n_before, n_after):
    """Run, change the servo target (a Control change the checkpoint must carry), run on."""
    sim.run(state, control, n_before)
    control.set_servo(control.model.n_bodies - 1, force_y=-5.0, mass=2e-6, damping=1e-3)
    sim.run(state, control, n_after)


def _assert_same_state(ref: dict, got: dict, device: str):
    if device == "cpu":
        for name in HISTORY_FIELDS:
            assert np.array_equal(ref[name], got[name]), f"{name} differs after the restart"
        return
    # CUDA: float atomics make the sum order (and grid cell order) vary from run to run
    for name in ("body_q", "body_qd", "slot_fn", "slot_ft", "slot_tangential", "node_offset"):
        scale = np.abs(ref[name]).max() + 1e-300
        assert np.allclose(ref[name], got[name], rtol=1e-6, atol=1e-9 * scale), name
    for name in ("step_index", "bond_intact", "slot_partner", "event_count"):
        assert np.array_equal(ref[name], got[name]), name
    n = int(ref["event_count"][0])
    pairs = lambda d: sorted(zip(d["event_bond"][:n], d["event_step"][:n]))  # noqa: E731
    assert pairs(ref) == pairs(got)


def test_restart_is_exact(device, tmp_path):
    # (the bonds break at steps 20, 21 and 32: the checkpoint at 25 has some broken, some not)
    n, m = 25, 175
    model, sim, state, control = bonded_scene(device)
    _run_with_drive_change(sim, state, control, n, m)
    reference = state.arrays()
    assert reference["event_count"][0] > 0 and reference["step_index"][0] == n + m

    model, sim, state, control = bonded_scene(device)
    _run_with_drive_change(sim, state, control, n, 0)
    events_at_n = int(state.event_count.numpy()[0])
    assert 0 < events_at_n < reference["event_count"][0]  # bonds break before and after the checkpoint
    path = ck.save_checkpoint(ck.checkpoint_path(tmp_path, n), model, state, control, {"phase": "test"}, dt=sim.dt)
    del model, sim, state, control

    model, _, state, control = bonded_scene(device)  # a fresh process would rebuild the same model
    ckpt = ck.load_checkpoint(path)
    extra = ck.restore(model, state, control, ckpt)
    assert extra == {"phase": "test"} and ckpt["step"] == n
    sim = Simulator(model, dt=ckpt["dt"], check_interval=50)
    sim.run(state, control, m)
    _assert_same_state(reference, state.arrays(), device)


def test_checkpoint_for_another_model_is_refused(tmp_path):
    model, sim, state, control = bonded_scene("cpu")
    path = ck.save_checkpoint(tmp_path / "c.h5", model, state, control, dt=sim.dt)
    other, _, other_state, other_control = bonded_scene("cpu", t_bond=6e6)
    with pytest.raises(ck.CheckpointMismatchError, match="law_sha256"):
        ck.restore(other, other_state, other_control, ck.load_checkpoint(path))
    b = ModelBuilder()
    b.add_body(rect(0, 0, A, A))
    small = b.finalize(ContactLaw(k_n=1e15, k_t=1e15), device="cpu")
    with pytest.raises(ck.CheckpointMismatchError, match="n_bodies: 7 in the checkpoint, 1 in this model"):
        ck.restore(small, small.state(), small.control(), ck.load_checkpoint(path))


@pytest.mark.parametrize("shift, accepted", [(1e-13, True), (1e-6, False)])
def test_tables_that_differ_by_round_off_only_are_accepted_on_resume(tmp_path, shift, accepted):
    """round_off=True (what a resume asks): a model whose geometry tables differ from the
    checkpoint's by round-off (the finalize's arithmetic on another numpy) is restored, with a
    warning; a larger difference is still refused, naming the table; without round_off, any
    difference is refused."""
    model, sim, state, control = bonded_scene("cpu")
    path = ck.save_checkpoint(tmp_path / "c.h5", model, state, control, dt=sim.dt)
    other, _, other_state, other_control = bonded_scene("cpu")
    other.q0_np = other.q0_np * (1.0 + shift)
    ckpt = ck.load_checkpoint(path)
    with pytest.raises(ck.CheckpointMismatchError, match="geometry_sha256"):
        ck.restore(other, other_state, other_control, ckpt)
    if accepted:
        with pytest.warns(UserWarning, match="round-off only"):
            ck.restore(other, other_state, other_control, ckpt, round_off=True)
        assert np.array_equal(other_state.body_q.numpy(), state.body_q.numpy())
    else:
        with pytest.raises(ck.CheckpointMismatchError, match="not round-off: q0 differs by"):
            ck.restore(other, other_state, other_control, ckpt, round_off=True)
    # a checkpoint from before the stored tables: the message says where it can resume
    old = dict(ckpt, packing={k: v for k, v in ckpt["packing"].items() if k not in ("node_body", "bond_lc")})
    with pytest.raises(ck.CheckpointMismatchError, match="predates checkpoints that carry their model"):
        ck.restore(other, other_state, other_control, old, round_off=True)


@pytest.mark.parametrize("noise, accepted", [(1e-19, True), (1e-12, False)])
def test_a_length_that_is_round_off_noise_is_measured_against_the_coordinates(tmp_path, noise, accepted):
    """Zero-gap bonds (a tessellated grain's shared edges) have reference gaps that are round-off
    noise, 1e-19 m at mm coordinates (the shear reference's all are): another machine's noise
    differs by 100 % of the table's largest value, which is still round-off of the coordinates
    they came from; a gap changed by 1e-12 m is not."""
    model, sim, state, control = bonded_scene("cpu")
    model.bond_gap0_np = np.full_like(model.bond_gap0_np, 1e-19)
    path = ck.save_checkpoint(tmp_path / "c.h5", model, state, control, dt=sim.dt)
    other, _, other_state, other_control = bonded_scene("cpu")
    other.bond_gap0_np = model.bond_gap0_np + noise * np.cos(np.arange(len(model.bond_gap0_np)))
    ckpt = ck.load_checkpoint(path)
    if accepted:
        with pytest.warns(UserWarning, match="round-off only"):
            ck.restore(other, other_state, other_control, ckpt, round_off=True)
    else:
        with pytest.raises(ck.CheckpointMismatchError, match="not round-off: bond_gap0 differs by"):
            ck.restore(other, other_state, other_control, ckpt, round_off=True)


def test_a_run_files_model_tables_stand_in_only_when_they_hash_to_the_checkpoint(tmp_path):
    from gouge_warp.io.hdf5 import RunFile

    model, sim, state, control = bonded_scene("cpu")
    ckpt = ck.load_checkpoint(ck.save_checkpoint(tmp_path / "c.h5", model, state, control, dt=sim.dt))
    with RunFile(tmp_path / "run.h5", {}, overwrite=True) as f:
        f.write_model(model)
    tables = ck.packing_from_run_file(tmp_path / "run.h5", ckpt["fingerprint"])
    assert tables is not None
    for name, value in tables.items():
        assert np.array_equal(value, ckpt["packing"].get(name, model.table(name))), name
    assert ck.packing_from_run_file(tmp_path / "missing.h5", ckpt["fingerprint"]) is None
    with h5py.File(tmp_path / "run.h5", "r+") as f:
        f["model/bond_gap0"][0] += 1e-15
    assert ck.packing_from_run_file(tmp_path / "run.h5", ckpt["fingerprint"]) is None


def _two_checkpoints(tmp_path):
    model, sim, state, control = bonded_scene("cpu")
    paths = []
    for _ in range(2):
        sim.run(state, control, 20)
        paths.append(ck.save_checkpoint(ck.checkpoint_path(tmp_path, state.step), model, state, control,
                                        {"step": state.step}, dt=sim.dt))
    return paths


def test_truncated_checkpoint_is_skipped(tmp_path):
    older, newer = _two_checkpoints(tmp_path)
    assert ck.latest_checkpoint(tmp_path) == newer
    data = newer.read_bytes()
    newer.write_bytes(data[: len(data) // 2])
    with pytest.raises(ck.CheckpointError, match="cannot be read"):
        ck.load_checkpoint(newer)
    with pytest.warns(UserWarning, match="skipping checkpoint"):
        assert ck.latest_checkpoint(tmp_path) == older


def test_corrupt_or_incomplete_checkpoint_is_skipped(tmp_path):
    older, newer = _two_checkpoints(tmp_path)
    with h5py.File(newer, "a") as f:  # silent corruption of one value
        f["state/body_q"][0, 0] += 1e-9
    with pytest.raises(ck.CheckpointError, match="checksum"):
        ck.load_checkpoint(newer)
    with h5py.File(newer, "a") as f:
        f.attrs["complete"] = 0
    with pytest.raises(ck.CheckpointError, match="incomplete"):
        ck.load_checkpoint(newer)
    with pytest.warns(UserWarning, match="skipping checkpoint"):
        assert ck.latest_checkpoint(tmp_path) == older


def test_non_numeric_dataset_is_refused(tmp_path):
    _, newer = _two_checkpoints(tmp_path)
    with h5py.File(newer, "a") as f:
        f.create_dataset("state/evil", data=np.array(["x"], dtype=h5py.string_dtype()))
    with pytest.raises(ck.CheckpointError, match="non-numeric"):
        ck.load_checkpoint(newer)


def test_failed_write_leaves_previous_checkpoint(tmp_path, monkeypatch):
    older, newer = _two_checkpoints(tmp_path)
    model, sim, state, control = bonded_scene("cpu")
    sim.run(state, control, 60)
    calls = {"n": 0}
    real = h5py.Group.create_dataset

    def failing(self, *args, **kw):  # the writer dies half-way through the datasets
        calls["n"] += 1
        if calls["n"] > 10:
            raise KeyboardInterrupt("killed")
        return real(self, *args, **kw)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    target = ck.checkpoint_path(tmp_path, 60)
    with pytest.raises(KeyboardInterrupt):
        ck.save_checkpoint(target, model, state, control, dt=sim.dt)
    monkeypatch.undo()
    assert not target.exists()
    assert not list(ck.checkpoint_dir(tmp_path).glob(TMP_PREFIX + "*"))
    assert ck.latest_checkpoint(tmp_path) == newer


_KILLED_WRITER = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    import numpy as np
    from test_io_checkpoint import bonded_scene
    from gouge_warp.io import checkpoint as ck
    model, sim, state, control = bonded_scene("cpu")
    ck.save_checkpoint(ck.checkpoint_path({run!r}, 0), model, state, control, dt=sim.dt)
    junk = np.random.default_rng(0).random(6_000_000)  # a slow write: 48 MB of noise
    arrays = state.arrays
    state.arrays = lambda: arrays() | {{"junk": junk}}
    print("ready", flush=True)
    for step in range(1, 1000):
        ck.save_checkpoint(ck.checkpoint_path({run!r}, step), model, state, control, dt=sim.dt)
""")


def test_killed_writer_leaves_a_valid_checkpoint(tmp_path):
    """SIGKILL during a checkpoint write: the newest file that validates is still there."""
    script = _KILLED_WRITER.format(tests=os.path.dirname(__file__), run=str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    try:
        for line in proc.stdout:  # Warp prints its banner first
            if line.strip() == "ready":
                break
        # kill while a temporary file is being written (polling: a fixed delay is flaky on a loaded machine)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not list(ck.checkpoint_dir(tmp_path).glob(TMP_PREFIX + "*")):
            time.sleep(0.01)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    latest = ck.latest_checkpoint(tmp_path)  # no warning: every final file is whole
    assert latest is not None
    for p in ck.list_checkpoints(tmp_path):
        ck.load_checkpoint(p)
    stale = remove_stale_temporaries(ck.checkpoint_dir(tmp_path))
    assert stale  # the writer was indeed killed in the middle of a write
    assert not list(ck.checkpoint_dir(tmp_path).glob(TMP_PREFIX + "*"))


def test_manager_interval_and_retention(tmp_path):
    model, sim, state, control = bonded_scene("cpu")
    mgr = ck.CheckpointManager(tmp_path, every_steps=30, keep=2)
    saved = []
    for _ in range(10):
        sim.run(state, control, 10)
        if mgr.due(state.step):
            saved.append(mgr.save(model, state, control, {"k": len(saved)}, dt=sim.dt).name)
    assert saved == ["ckpt_000000030.h5", "ckpt_000000060.h5", "ckpt_000000090.h5"]
    assert [p.name for p in ck.list_checkpoints(tmp_path)] == saved[-2:]
    assert ck.load_checkpoint(mgr.latest())["extra"] == {"k": 2}
    with pytest.raises(ValueError, match="every_steps"):
        ck.CheckpointManager(tmp_path, every_steps=0)


def test_generator_state_round_trip():
    rng = np.random.default_rng(42)
    rng.random(7)
    saved = json.loads(json.dumps(ck.generator_state(rng)))  # through JSON, as in a checkpoint
    expected = rng.random(5)
    assert np.array_equal(ck.generator_from_state(saved).random(5), expected)
    mt = np.random.Generator(np.random.MT19937(3))
    mt_saved = json.loads(json.dumps(ck.generator_state(mt)))
    assert np.array_equal(ck.generator_from_state(mt_saved).random(3), mt.random(3))
    with pytest.raises(ck.CheckpointError, match="bit generator"):
        ck.generator_from_state({"bit_generator": "os.system"})


def test_extra_must_be_json(tmp_path):
    model, sim, state, control = bonded_scene("cpu")
    with pytest.raises(TypeError, match="JSON"):
        ck.save_checkpoint(tmp_path / "c.h5", model, state, control, {"bad": object()}, dt=sim.dt)
    assert not (tmp_path / "c.h5").exists()
    ck.save_checkpoint(tmp_path / "c.h5", model, state, control, {"x": np.float64(2.5), "v": np.arange(3)},
                       dt=sim.dt)
    assert ck.load_checkpoint(tmp_path / "c.h5")["extra"] == {"x": 2.5, "v": [0, 1, 2]}
