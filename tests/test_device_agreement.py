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
