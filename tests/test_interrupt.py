"""Ctrl-C or SIGTERM stops a run at its next record with a checkpoint; a second one interrupts."""

import json
import signal

import numpy as np
import pytest

from gouge_warp.scenarios.batch_run import run_batched
from gouge_warp.scenarios.brazilian import BrazilianScene
from gouge_warp.scenarios.interrupt import StopOnSignal
from gouge_warp.scenarios.runner import resume_run, run_scene
from gouge_warp.simulator import Simulator

MICRO = dict(disc_diameter=60e-6, subgrain_size=10e-6, platen_velocity=1.0, max_strain=0.004, record_strain=1e-4,
             snapshot_every=10, device="cpu", vtk=False)


def micro(**kw):
    return BrazilianScene(BrazilianScene.configure("quick", None, MICRO | kw))


def signal_after_chunk(monkeypatch, chunk: int, signum=signal.SIGINT):
    """The process receives ``signum`` as the ``chunk``-th chunk of steps returns."""
    original, calls = Simulator.run, []

    def run(self, *a, **kw):
        out = original(self, *a, **kw)
        calls.append(1)
        if len(calls) == chunk:
            signal.raise_signal(signum)
        return out

    monkeypatch.setattr(Simulator, "run", run)


@pytest.fixture
def python_ctrl_c():
    """SIGINT handled as in an interactive Python (KeyboardInterrupt), whatever this process
    inherited: a test run started in the background by a shell (`... &`, as CI jobs may be)
    inherits SIGINT ignored, and Python then installs no handler of its own."""
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, inherited)


def test_first_signal_asks_second_interrupts_and_handlers_come_back(python_ctrl_c):
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with StopOnSignal() as request:
        assert not request.requested
        signal.raise_signal(signal.SIGTERM)  # caught: the process goes on
        assert request.requested and request.signal_name == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)  # the second: Python's own Ctrl-C
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before


def test_a_signal_the_process_ignores_stays_ignored(python_ctrl_c):
    """A job started in the background by a shell inherits SIGINT ignored, so that a Ctrl-C in
    the terminal leaves it alone: the run must not take that Ctrl-C as a stop. SIGTERM still
    asks for one."""
    inherited = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with StopOnSignal() as request:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            signal.raise_signal(signal.SIGINT)
            assert not request.requested
            signal.raise_signal(signal.SIGTERM)
            assert request.signal_name == "SIGTERM"
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, inherited)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_run_at_its_next_record_and_resume_finishes_it(tmp_path, monkeypatch, signum,
                                                                         python_ctrl_c):
    full, cut = tmp_path / "full", tmp_path / "cut"
    run_scene(micro(), full, progress=False)
    signal_after_chunk(monkeypatch, 3, signum)
    stopped = run_scene(micro(), cut, progress=False)
    monkeypatch.undo()
    assert stopped["stopped"] is True
    assert not (cut / "summary.json").exists()
    assert list((cut / "checkpoints").glob("*")), "the stop must leave a checkpoint"
    log = (cut / "run.log").read_text()
    assert f"a stop request ({signal.Signals(signum).name})" in log and "gouge-warp resume" in log
    assert len(np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1, ndmin=2)) == 3  # the records so far
    assert resume_run(cut, progress=False) == 0
    a = np.loadtxt(full / "series.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cut / "series.csv", delimiter=",", skiprows=1)
    assert np.array_equal(a, b, equal_nan=True)  # the CPU path is deterministic: the same run


def test_a_signal_stops_every_member_of_a_batch_each_resumable(tmp_path, monkeypatch):
    outs = [tmp_path / "w0", tmp_path / "w1"]
    signal_after_chunk(monkeypatch, 4, signal.SIGTERM)
    res = run_batched([micro(seed=0), micro(seed=1)], outs, progress=False)
    monkeypatch.undo()
    assert all(isinstance(r, dict) and r.get("stopped") for r in res)
    for out in outs:
        assert not (out / "summary.json").exists()
        assert "a stop request (SIGTERM)" in (out / "run.log").read_text()
    assert resume_run(outs[1], progress=False) == 0
    run_scene(micro(seed=1), tmp_path / "alone", progress=False)
    assert (outs[1] / "series.csv").read_text() == (tmp_path / "alone" / "series.csv").read_text()
