"""A clean stop on Ctrl-C or ``kill``: the run ends at its next record with a checkpoint.

A long run interrupted by SIGINT (Ctrl-C) or SIGTERM (``kill``, a batch system's end of job)
used to die mid-chunk: its series and run file kept what the last flush had written and the
newest checkpoint was up to ``checkpoint_every_s`` old. Inside :class:`StopOnSignal` the first
such signal only asks the run to stop; the Runner then stops at its next record exactly as at
``max_wall_time_s`` (checkpoint, flush, the plots so far, the resume command in run.log). A
second signal is not caught: it acts as it would have (KeyboardInterrupt, or the process ends),
for a run that will not get to its next record.

A signal the process was started with ignored stays ignored (Python's own rule for SIGINT): a
job a shell puts in the background (`... &`, `nohup`) inherits SIGINT ignored so that a Ctrl-C
in the terminal leaves it alone, and a run should not take that Ctrl-C as its stop. SIGTERM
(``kill``) still stops such a job cleanly.

Handlers can be installed only in the main thread; elsewhere (a Dask worker's thread) the
request never comes and the run behaves as before.
"""

from __future__ import annotations

import signal
import threading


class StopRequest:
    """Whether a stop was asked for, and by which signal (its name, e.g. "SIGINT")."""

    def __init__(self):
        self.signal_name: str | None = None

    @property
    def requested(self) -> bool:
        return self.signal_name is not None

    def reason(self) -> str:
        """The words of run.log's "stopped at ..." line."""
        return f"a stop request ({self.signal_name})"


class StopOnSignal:
    """Context manager: SIGINT and SIGTERM set the request (the first one); the handlers that
    were there before come back on exit, or at the second signal, which they then handle. A
    signal ignored on entry (SIG_IGN) is left ignored."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, request: StopRequest | None = None):
        self.request = request if request is not None else StopRequest()
        self._previous: dict[int, object] = {}

    def __enter__(self) -> StopRequest:
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                if signal.getsignal(s) is signal.SIG_IGN:
                    continue
                self._previous[s] = signal.signal(s, self._handle)
        return self.request

    def __exit__(self, *exc) -> None:
        self._restore()

    def _restore(self) -> None:
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous = {}

    def _handle(self, signum, frame) -> None:
        if self.request.requested:  # the second one: the old behaviour, now
            self._restore()
            signal.raise_signal(signum)
            return
        self.request.signal_name = signal.Signals(signum).name
