"""Progress bars and the run log.

:class:`Progress` wraps a tqdm bar counting steps: it shows the phase, steps per second, an ETA
when the phase's total is known, and whatever the scene passes as postfix (simulated time,
strain, displacement). It stays silent when stderr is not a terminal (batch jobs, CI, pipes)
or when asked to. :func:`setup_run_logger` sends the package's log records to ``run.log`` in
the run folder.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from tqdm import tqdm

LOG_NAME = "run.log"
_LOG_FORMAT = "%(asctime)s %(levelname)-7s %(name)s: %(message)s"


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


class Progress:
    """A step counter with a bar on terminals.

    total: steps expected in the current phase (None: no ETA). phase: shown before the bar.
    disable: True silences the bar; None (default) silences it when stderr is not a terminal.
    """

    def __init__(self, total: int | None = None, phase: str = "", disable: bool | None = None,
                 file=None, mininterval: float = 0.5):
        stream = file if file is not None else sys.stderr
        if disable is None:
            isatty = getattr(stream, "isatty", None)
            disable = not (isatty is not None and isatty())
        self.disabled = bool(disable)
        self.steps = 0
        self._bar = tqdm(total=total, desc=phase, unit="step", unit_scale=True, dynamic_ncols=True,
                         disable=self.disabled, file=stream, mininterval=mininterval, leave=True)

    def update(self, steps: int, **postfix) -> None:
        """Count ``steps`` more steps; postfix values (e.g. t=1.2e-5, strain=0.01) are shown after the bar."""
        self.steps += int(steps)
        if postfix and not self.disabled:
            self._bar.set_postfix({k: _fmt(v) for k, v in postfix.items()}, refresh=False)
        self._bar.update(int(steps))

    def set_total(self, total: int | None) -> None:
        """Re-estimate the steps of the phase (a scene that knows its progress as a fraction)."""
        self._bar.total = total
        self._bar.refresh()

    def set_phase(self, phase: str, total: int | None = None) -> None:
        """Start a new phase: the bar restarts at 0 with its own total (steps) and rate."""
        self._bar.reset(total=total)
        self._bar.set_description_str(phase)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _TqdmHandler(logging.Handler):
    """Console log output that does not break a running progress bar."""

    def emit(self, record):
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # a log line must never end a run
            self.handleError(record)


def setup_run_logger(run_dir: str | Path, level: int = logging.INFO, console: bool = False) -> logging.Logger:
    """Log the package's records (logger ``gouge_warp`` and its children) to ``run_dir/run.log``.

    Appends to an existing log (a resumed run continues it). A second call, for another run in
    the same process, moves the file output to the new folder. console: also print records on
    stderr (through tqdm, so that bars stay intact). Returns the ``gouge_warp.run`` logger.
    """
    path = Path(run_dir) / LOG_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    pkg = logging.getLogger("gouge_warp")
    for h in list(pkg.handlers):
        if getattr(h, "_gouge_run", False):
            pkg.removeHandler(h)
            h.close()
    handlers: list[logging.Handler] = [logging.FileHandler(path, encoding="utf-8")]
    if console:
        handlers.append(_TqdmHandler())
    for h in handlers:
        h.setFormatter(logging.Formatter(_LOG_FORMAT))
        h._gouge_run = True
        pkg.addHandler(h)
    pkg.setLevel(level)
    return logging.getLogger("gouge_warp.run")
