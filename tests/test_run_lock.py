"""One process at a time in a run folder: a run or resume of a folder that another live process
is writing is refused (naming it) before anything there changes; the lock goes with the process,
however it ends."""

import json
import os
import signal
import subprocess
import sys
import textwrap

import pytest

from gouge_warp.cli import main
from gouge_warp.scenarios.brazilian import BrazilianScene
from gouge_warp.scenarios.run_folder import RunFolder, RunFolderBusyError, lock_holder
from gouge_warp.scenarios.run_status import describe, format_status
from gouge_warp.scenarios.runner import resume_run, run_scene

pytest.importorskip("fcntl")

MICRO = dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.004, record_strain=1e-4,
             snapshot_every=10, device="cpu", vtk=False)


def micro(**kw):
    return BrazilianScene(BrazilianScene.configure("quick", None, MICRO | kw))


@pytest.fixture
def holder():
    """Start a process that takes a folder's lock (as a run does) and keeps it until killed."""
    procs = []

    def start(folder):
        code = textwrap.dedent(f"""
            from gouge_warp.scenarios.run_folder import RunFolder
            f = RunFolder({str(folder)!r}); f.lock(); print("locked", flush=True)
            import time; time.sleep(600)
        """)
        p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
        procs.append(p)
        assert p.stdout.readline().strip() == "locked"
        return p

    yield start
    for p in procs:
        p.kill()
        p.wait()


def files(folder):
    return {p.name: p.stat().st_mtime_ns for p in folder.iterdir()}


def test_resume_of_a_folder_in_use_is_refused_and_goes_once_its_process_is_gone(tmp_path, holder):
    out = tmp_path / "cut"
    run_scene(micro(max_wall_time_s=1e-6), out, progress=False)
    p = holder(out)
    before = files(out)
    who = lock_holder(out)
    assert who["pid"] == p.pid and who["host"]
    with pytest.raises(RunFolderBusyError, match=rf"in use by another gouge-warp process \(pid {p.pid} on "):
        resume_run(out, progress=False)
    assert files(out) == before  # nothing written, nothing moved
    s = describe(out)
    assert s["state"] == "running" and s["holder"]["pid"] == p.pid  # (its log still ends with a stop)
    assert f"by pid {p.pid} on " in format_status(s)
    p.send_signal(signal.SIGKILL)  # the lock goes with the process, however it ends
    p.wait()
    assert lock_holder(out) is None and describe(out)["state"] == "stopped"
    assert resume_run(out, progress=False, overrides={"max_wall_time_s": 1e6}) == 0
    assert describe(out)["state"] == "finished"


def test_a_new_run_into_a_folder_in_use_is_refused_before_its_build(tmp_path, holder, capsys):
    out = tmp_path / "busy"
    out.mkdir()
    p = holder(out)
    before = files(out)
    code = main(["run", "brazilian", "--out", str(out), "--overwrite", "--quiet", "--set", "device=cpu"])
    assert code == 2
    assert f"{out} is in use by another gouge-warp process (pid {p.pid}" in capsys.readouterr().err
    assert files(out) == before


def test_the_lock_is_given_back_at_the_end_of_a_run_and_of_a_failed_one(tmp_path):
    out = tmp_path / "twice"
    run_scene(micro(max_wall_time_s=1e-6), out, progress=False)
    assert lock_holder(out) is None
    resume_run(out, progress=False)  # the same process takes it again
    assert lock_holder(out) is None
    assert json.loads((out / "run.lock").read_text())["pid"] == os.getpid()
    folder = RunFolder(out)
    folder.lock()
    with pytest.raises(RunFolderBusyError):  # (two opens of the lock in one process conflict too)
        RunFolder(out).lock()
    folder.release()
    RunFolder(out).lock()
