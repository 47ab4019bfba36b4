"""`gouge-warp status`: a run folder read back as finished, stopped, running or killed."""

import json
import shutil

import h5py
import pytest

from gouge_warp.cli import main
from gouge_warp.io.checkpoint import list_checkpoints
from gouge_warp.scenarios.brazilian import BrazilianScene
from gouge_warp.scenarios.run_status import describe, format_status
from gouge_warp.scenarios.runner import resume_run, run_scene

MICRO = dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.004, record_strain=1e-4,
             snapshot_every=10, device="cpu", vtk=False)


def micro(**kw):
    return BrazilianScene(BrazilianScene.configure("quick", None, MICRO | kw))


def test_finished_run(tmp_path):
    summary = run_scene(micro(), tmp_path / "done", progress=False)
    s = describe(tmp_path / "done")
    assert s["state"] == "finished" and s["steps"] == summary["steps"] and s["segments"] == 1
    assert "progress" not in s  # (a finished run says how it ended instead)
    assert s["checkpoint"]["step"] == summary["steps"]
    assert float(s["last_record"]["axial_strain"][0]) > 0 and s["last_record"]["sigma_eq"][1] == "Pa"


def test_stopped_run_moved_elsewhere_names_its_new_folder_and_how_far_it_got(tmp_path):
    stopped = run_scene(micro(max_wall_time_s=1e-6), tmp_path / "cut", progress=False)
    shutil.move(tmp_path / "cut", tmp_path / "moved")
    s = describe(tmp_path / "moved")
    assert s["state"] == "stopped" and "wall-time limit" in s["why"]
    assert s["resume"] == f"gouge-warp resume {tmp_path / 'moved'}"
    assert s["checkpoint"]["step"] == s["step"] == stopped["steps"]
    p = s["progress"]
    assert p["column"] == "axial_strain" and p["target"] == pytest.approx(0.004) and 0 < p["fraction"] < 1
    text = format_status(s)
    assert f"continue with: gouge-warp resume {tmp_path / 'moved'}" in text
    assert f"axial_strain {p['value']:.4g} of 0.004 (max_strain), {100 * p['fraction']:.1f} %" in text


def test_a_log_without_an_end_line_and_a_free_lock_reads_as_killed(tmp_path):
    """(A held lock reads as running: tests/test_run_lock.py.) A folder of a run from before
    run.lock existed can only say "running or killed"."""
    run_scene(micro(max_wall_time_s=1e-6), tmp_path / "cut", progress=False)
    log = tmp_path / "cut" / "run.log"
    log.write_text("".join(l for l in log.read_text().splitlines(True) if "stopped at" not in l))
    s = describe(tmp_path / "cut")
    assert s["state"] == "killed"
    assert f"killed, or its machine lost; continue from the newest checkpoint with: gouge-warp resume " \
           f"{tmp_path / 'cut'}" in format_status(s)
    (tmp_path / "cut" / "run.lock").unlink()
    assert describe(tmp_path / "cut")["state"] == "running or killed"


def test_the_speed_record_of_a_run_packed_while_it_ran_comes_from_its_newest_checkpoint(tmp_path):
    """benchmarks/reference_records.py on a folder copied off a machine mid-run (the H100 shear
    reference, 2026-12-22): no summary and no segment that stopped, so its steps and wall time
    are its newest checkpoint's."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import reference_records

    run_scene(micro(max_wall_time_s=1e-6), tmp_path / "cut", progress=False)
    log = tmp_path / "cut" / "run.log"
    log.write_text("".join(l for l in log.read_text().splitlines(True) if "stopped at" not in l))
    newest = list_checkpoints(tmp_path / "cut")[-1]
    with h5py.File(newest, "r") as f:
        step, wall = int(f.attrs["step"]), json.loads(f.attrs["extra_json"])["wall_time_before_s"]
    rec = reference_records.record(tmp_path / "cut")
    assert not rec["finished"] and rec["steps"] == step > 0 and rec["wall_time_s"] == wall > 0
    assert rec["steps_per_s"] == pytest.approx(step / wall) and newest.name in rec["wall_time_from"]
    assert not (tmp_path / "cut" / "summary.json").exists()
    shutil.rmtree(tmp_path / "cut" / "checkpoints")
    with pytest.raises(ValueError, match="no checkpoint with its clock"):
        reference_records.record(tmp_path / "cut")


def test_status_of_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert main(["status", str(tmp_path)]) == 2
    assert "not a run folder (no config.json)" in capsys.readouterr().err



def test_rate_between_the_two_newest_checkpoints_foretells_the_rest_of_the_run(tmp_path):
    """Stopped twice by the step limit (a checkpoint each), the status gives the run's speed
    between the two and the run time to its target at that speed; resumed to the end, the run
    takes about that long (the micro disc's strain grows linearly in steps; each segment's run
    time includes its build, which the estimate counts in its rate: within 1 to 1.4x here, and a
    loose factor for a shared machine)."""
    out = tmp_path / "twice"
    run_scene(micro(max_steps=300), out, progress=False)
    resume_run(out, progress=False, overrides={"max_steps": 600})
    s = describe(out)
    r = s["rate"]
    assert r["between_steps"] == [300, s["step"]] and 600 <= s["step"] < 1000
    assert r["steps_per_s"] > 0 and r["progress_per_s"] > 0
    assert "; at that rate the target is " in format_status(s)
    with h5py.File(list_checkpoints(out)[-1], "r") as f:  # the run time at the second stop
        before = json.loads(f.attrs["extra_json"])["wall_time_before_s"]
    resume_run(out, progress=False, overrides={"max_steps": 10**9})
    rest = json.loads((out / "summary.json").read_text())["wall_time_s"] - before
    assert 0.25 < r["remaining_wall_s"] / rest < 4.0


def test_a_disc_past_its_failure_shows_progress_to_where_it_will_end(tmp_path):
    """A Brazilian disc stops post_failure_strain past its peak, mostly long before max_strain:
    before failure the status says max_strain "or sooner"; after it, the target is the strain
    the run then ends at, read from the records alone: the resumed run's last record is the
    first one past it."""
    out = tmp_path / "disc"
    run_scene(micro(max_strain=0.04, max_steps=1000), out, progress=False)
    p = describe(out)["progress"]
    assert p["target"] == pytest.approx(0.04) and p["of"] == "max_strain" and "or sooner" in p["note"]
    resume_run(out, progress=False, overrides={"max_steps": 6000})
    s = describe(out)
    p = s["progress"]
    assert s["state"] == "stopped" and p["of"] == "its end" and p["note"].startswith("failed at axial_strain")
    assert 0.5 < p["fraction"] < 1 and p["target"] < 0.04
    assert f"of {p['target']:.4g} (its end), {100 * p['fraction']:.1f} %; failed at" in format_status(s)
    resume_run(out, progress=False, overrides={"max_steps": 10**9})
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end_reason"] == "post_failure_strain"
    last = float(describe(out)["last_record"]["axial_strain"][0])
    assert p["target"] <= last < p["target"] + 1.01 * MICRO["record_strain"]  # (the first record past it)


def test_a_run_moved_between_devices_keeps_each_segments_device_and_rate_apart(tmp_path):
    """A run stopped on one device and resumed on another (the H100 shear reference ended on the
    CPU, 2026-12-22): run.log names each segment's device, and the speed record gives each
    device's steps and rate apart rather than one blend."""
    import sys
    from pathlib import Path

    from gouge_warp.scenarios.run_status import log_segments

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import reference_records

    cut = tmp_path / "cut"
    run_scene(micro(max_wall_time_s=1e-6), cut, progress=False)
    resume_run(cut, progress=False, overrides={"max_wall_time_s": 1e-6})
    segs = log_segments((cut / "run.log").read_text())
    assert len(segs) == 2 and segs[0]["device"] == "cpu" and segs[1]["device"].startswith("cpu")
    # the first segment as if it had run elsewhere: the record keeps the two apart
    log = (cut / "run.log").read_text().replace('"device": "cpu"', '"device": "cuda:0"', 1)
    (cut / "run.log").write_text(log)
    rec = reference_records.record(cut)
    assert set(rec["by_device"]) == {"cuda:0", segs[1]["device"]}
    assert sum(d["steps"] for d in rec["by_device"].values()) == rec["timed_steps"]
