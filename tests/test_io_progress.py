"""Progress bar (quiet off a terminal) and the run log."""

import io
import logging

from gouge_warp.io.progress import Progress, setup_run_logger


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_progress_is_quiet_off_a_terminal():
    out = io.StringIO()
    with Progress(total=100, phase="shear", file=out) as bar:
        bar.update(50, t=1e-5, strain=0.01)
        assert bar.disabled and bar.steps == 50
    assert out.getvalue() == ""


def test_progress_shows_phase_rate_and_postfix_on_a_terminal():
    out = _Terminal()
    with Progress(total=100, phase="compaction", file=out, mininterval=0) as bar:
        bar.update(40, t=1.5e-6, strain=0.0123456)
        bar.set_phase("shear", total=10)
        bar.update(5, displacement=2e-4)
    text = out.getvalue()
    assert "compaction" in text and "shear" in text
    assert "strain=0.01235" in text and "displacement=0.0002" in text
    assert "step/s" in text or "s/step" in text


def test_run_logger_writes_run_log_and_moves_with_the_run(tmp_path):
    log = setup_run_logger(tmp_path / "a")
    log.info("first run")
    logging.getLogger("gouge_warp.io.checkpoint").warning("from a module")
    log2 = setup_run_logger(tmp_path / "b")
    log2.info("second run")
    for h in logging.getLogger("gouge_warp").handlers:
        h.flush()
    a = (tmp_path / "a" / "run.log").read_text()
    b = (tmp_path / "b" / "run.log").read_text()
    assert "first run" in a and "from a module" in a and "second run" not in a
    assert "second run" in b
    pkg = logging.getLogger("gouge_warp")
    assert sum(getattr(h, "_gouge_run", False) for h in pkg.handlers) == 1
    for h in list(pkg.handlers):
        pkg.removeHandler(h)
        h.close()
