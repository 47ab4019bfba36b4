"""benchmarks/device_agreement.py compares two run folders: it must see when the two runs did not
start from the same sample (two machines can generate a scene's sample differently), since then
their difference says nothing about the devices."""

import shutil
import sys
from pathlib import Path

import h5py
import pytest
from test_scenes import micro

from gouge_warp.scenarios.runner import run_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import device_agreement  # noqa: E402


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("agreement") / "run"
    run_scene(micro(snapshot_every=0), out, progress=False)
    return out


def test_a_copy_of_a_run_agrees_with_it_in_sample_summary_and_series(finished_run, tmp_path):
    twin = tmp_path / "twin"
    shutil.copytree(finished_run, twin)
    out = device_agreement.compare(finished_run, twin)
    assert out["sample_max_difference_m"] == 0.0
    assert out["summary"]["diametral_strength_pa"]["relative"] == 0.0
    assert all(c["max_relative"] == 0.0 for c in out["series"].values())


def test_runs_from_samples_that_differ_are_told_apart(finished_run, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(finished_run, moved)
    with h5py.File(moved / "run.h5", "r+") as f:
        table = f["model"]["body_position0"]
        q = table[()]
        q[3, 0] += 2.5e-7  # one subgrain placed a quarter micrometre away
        table[...] = q
    assert device_agreement.sample_difference(finished_run, moved) == pytest.approx(2.5e-7, rel=1e-6)
    assert device_agreement.compare(finished_run, moved)["sample_max_difference_m"] == pytest.approx(2.5e-7, rel=1e-6)
    (moved / "run.h5").unlink()
    assert device_agreement.sample_difference(finished_run, moved) is None  # nothing to compare with


def test_a_key_one_older_run_lacks_passes_only_when_allowed_and_a_changed_value_never():
    """An older run's config.json may lack a parameter added since (the 1 mm/s disc's first segment
    predates `unloaded_fraction`): refused unless --allow-absent, and listed; a value that differs
    stays a difference either way, inside the units table too."""
    new = {"k_n": 5.6e15, "unloaded_fraction": 0.01, "units": {"k_n": "Pa/m", "unloaded_fraction": "-"}}
    old = {"k_n": 5.6e15, "units": {"k_n": "Pa/m"}}
    assert device_agreement.config_differences(old, new) == (["units", "unloaded_fraction"], ["unloaded_fraction"])
    assert device_agreement.config_differences(old, new, allow_absent=True) == ([], ["unloaded_fraction"])
    changed = dict(old, k_n=4.2e15, units={"k_n": "N/m^2"})
    assert device_agreement.config_differences(changed, new, allow_absent=True)[0] == ["k_n", "units"]
