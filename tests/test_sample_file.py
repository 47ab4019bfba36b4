"""Runs built from a saved sample (``sample_file``): every run keeps the sample it started from,
and another run started from that file has the same bodies and the same series to the last bit,
whatever this machine's generator would make (it regenerates the 70-grain shear sample 6.8 um
away from the GPU machine's, and the oedometer's 5.3 nm: docs/shear_and_oedometer.md)."""

import json

import numpy as np
import pytest

from gouge_warp.geometry.sample import load_sample_npz, save_sample_npz
from gouge_warp.scenarios.brazilian import BrazilianScene
from gouge_warp.scenarios.runner import run_scene

MICRO = dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.002, record_strain=1e-4,
             snapshot_every=0, vtk=False, device="cpu")


def micro(**kw):
    return BrazilianScene(BrazilianScene.configure("quick", None, MICRO | kw))


def _jitter_generation(monkeypatch, shift):
    """This machine's generator made to place every subgrain ``shift`` m away, as another
    machine's does."""
    original = BrazilianScene.make_sample

    def moved(self):
        s = original(self)
        s.polygons = [p + shift for p in s.polygons]
        return s

    monkeypatch.setattr(BrazilianScene, "make_sample", moved)


def test_a_run_started_from_another_runs_sample_has_its_bodies_and_series(tmp_path, monkeypatch):
    first = tmp_path / "first"
    run_scene(micro(), first, progress=False)
    assert (first / "sample.npz").exists()
    digest = json.loads((first / "config.json").read_text())["sample_digest"]
    series = np.loadtxt(first / "series.csv", delimiter=",", skiprows=1)

    # another machine's generator: 3 nm away, so a run from the seed starts from other bodies...
    _jitter_generation(monkeypatch, 3e-9)
    elsewhere = tmp_path / "elsewhere"
    run_scene(micro(), elsewhere, progress=False)
    assert json.loads((elsewhere / "config.json").read_text())["sample_digest"] != digest
    # ...and one from the first run's sample.npz starts from the first run's, and repeats it
    again = tmp_path / "again"
    run_scene(micro(sample_file=str(first / "sample.npz")), again, progress=False)
    cfg = json.loads((again / "config.json").read_text())
    assert cfg["sample_digest"] == digest and cfg["sample_file"] == str(first / "sample.npz")
    assert np.array_equal(np.loadtxt(again / "series.csv", delimiter=",", skiprows=1), series, equal_nan=True)
    assert "built from sample_file" in (again / "run.log").read_text()


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A micro disc's sample.npz (from `gouge-warp sample`'s writer)."""
    from gouge_warp.scenarios.runner import Runner

    scene = micro()
    Runner(scene, progress=False).build()
    path = tmp_path_factory.mktemp("sample") / "sample.npz"
    save_sample_npz(scene.sample, path)
    return path


@pytest.mark.parametrize("kw, words", [
    (dict(seed=3), "seed = 0 in the file, 3 here"),
    (dict(subgrain_size=8e-6), "subgrain_size = 1e-05 in the file, 8e-06 here"),
])
def test_a_sample_made_with_other_geometry_is_refused_naming_each_difference(tmp_path, saved, kw, words):
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="sample_file") as err:
        run_scene(micro(sample_file=str(saved), **kw), out, progress=False)
    assert words in str(err.value)
    assert not out.exists()  # refused before anything was written


def test_a_missing_foreign_or_broken_sample_file_is_refused(tmp_path, saved):
    with pytest.raises(ValueError, match="sample_file .* does not exist"):
        run_scene(micro(sample_file=str(tmp_path / "nothing.npz")), tmp_path / "a", progress=False)
    other = load_sample_npz(saved)
    other.info["preset"] = "oedometer"
    save_sample_npz(other, tmp_path / "oedometer.npz")
    with pytest.raises(ValueError, match="holds a oedometer sample; this run is brazilian"):
        run_scene(micro(sample_file=str(tmp_path / "oedometer.npz")), tmp_path / "b", progress=False)
    (tmp_path / "broken.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="is not a sample.npz"):
        run_scene(micro(sample_file=str(tmp_path / "broken.npz")), tmp_path / "c", progress=False)
    assert not any((tmp_path / n).exists() for n in "abc")


def test_a_run_from_a_sample_file_resumes_without_it(tmp_path, saved):
    """A resume takes the checkpoint's polygons: a sample file moved away since does not stop it
    (the sample is regenerated for the bodies' order and bonds, and replaced), and the run
    finishes as the uninterrupted one."""
    from gouge_warp.scenarios.runner import resume_run

    kept = tmp_path / "kept.npz"
    kept.write_bytes(saved.read_bytes())
    full, cut = tmp_path / "full", tmp_path / "cut"
    run_scene(micro(sample_file=str(kept)), full, progress=False)
    run_scene(micro(sample_file=str(kept), max_wall_time_s=1e-6), cut, progress=False)
    kept.unlink()
    assert resume_run(cut, progress=False, overrides={"max_wall_time_s": None}) == 0
    assert "is not here; the sample is regenerated" in (cut / "run.log").read_text()
    a = np.loadtxt(full / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1)
    assert np.array_equal(a, b, equal_nan=True)


def test_the_sample_agreement_benchmark_rebuilds_a_file_on_this_machine(tmp_path, saved, monkeypatch, capsys):
    """benchmarks/sample_agreement.py, which asks a GPU machine whether it regenerates a sample:
    on the machine that wrote the file, the regenerated sample is the file's (distance 0), and
    the scene built from the file has the file's digest (exit status 0)."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "sample_agreement.py"
    spec = importlib.util.spec_from_file_location("sample_agreement", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    monkeypatch.setattr(sys, "argv", ["sample_agreement.py", str(saved), "--json", str(tmp_path / "a.json")])
    assert mod.main() == 0
    out = json.loads((tmp_path / "a.json").read_text())
    assert out["regenerated_max_distance_m"] == 0.0 and out["same_topology"]
    assert out["file_digest"] == out["regenerated_digest"] == out["built_from_file_digest"]


def test_a_cohort_of_seeds_with_one_sample_file_is_refused_before_it_starts(tmp_path, saved):
    from gouge_warp.scenarios.sweep import run_cohort

    with pytest.raises(ValueError, match="sample_file holds one sample, and a cohort makes one per seed"):
        run_cohort("brazilian", [0, 1], tmp_path / "cohort", {"sample_file": str(saved)}, preset="quick",
                   device="cpu", quiet=True, workers=0)
    assert not (tmp_path / "cohort").exists()
