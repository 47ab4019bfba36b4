"""RunFolder: the files of one run (docs/output.md) and who writes them.

config.json (the resolved configuration), series_units.json and series.csv (one row per
record), run.h5 (model tables, series, snapshots, events; gouge_warp.io.hdf5.RunFile) and
run.log. Snapshots, VTK files and checkpoints are the Runner's. A run that fails before its first
step leaves the folder as it found it: the folder itself is removed if the run created it,
otherwise only the files the run added.

One process at a time: a run or resume holds an advisory lock on the folder's ``run.lock`` (who
holds it: pid, host, start, in the file) for as long as it writes there, so that a second
``gouge-warp resume`` of a run still going (a batch job submitted twice, a resume typed in another
terminal) is refused instead of interleaving its rows, snapshots and checkpoints with the first
one's. The operating system drops the lock when the process ends, however it ends (a kill -9 or a
lost node leaves no stale lock to clean up); the file itself stays, harmless.
"""

from __future__ import annotations

import csv
import datetime
import io
import json
import logging
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from gouge_warp.io.atomic import atomic_write_text
from gouge_warp.jsonable import json_text

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory lock, a second process is not refused
    fcntl = None

LOCK_NAME = "run.lock"


class RunFolderBusyError(ValueError):
    """Another live process writes to this run folder (it holds the folder's run.lock)."""


def busy_error(path: Path, who: dict) -> RunFolderBusyError:
    return RunFolderBusyError(
        f"{path} is in use by another gouge-warp process (pid {who.get('pid', '?')} on {who.get('host', '?')}, "
        f"since {who.get('since', '?')}): wait for it to stop, or stop it (Ctrl-C or SIGTERM stops it at its "
        f"next record with a checkpoint); `gouge-warp status {path}` says where it stands")


def refuse_if_busy(path: str | Path) -> None:
    """RunFolderBusyError when a live process holds the folder's lock (a check before a long
    build; the lock itself is taken by RunFolder.claim or RunFolder.lock)."""
    who = lock_holder(path)
    if who is not None:
        raise busy_error(Path(path), who)


def lock_holder(path: str | Path) -> dict | None:
    """Who holds the run folder's lock (pid, host, since, command: what run.lock says), or None
    when no live process does. Takes nothing: a free lock is let go at once."""
    lock = Path(path) / LOCK_NAME
    if fcntl is None or not lock.exists():
        return None
    with open(lock) as f:  # (read-only: a folder one may only read can still be asked)
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return _holder_of(f)
        except OSError:  # a filesystem without locks: nobody can be said to hold it
            return None
        fcntl.flock(f, fcntl.LOCK_UN)
    return None


def _holder_of(f) -> dict:
    """What an open run.lock says of its holder ({} where it says nothing readable)."""
    f.seek(0)
    try:
        return json.loads(f.read() or "{}")
    except ValueError:
        return {}


def write_json(path: Path, data: dict) -> None:
    """``data`` as indented JSON (see gouge_warp.jsonable), written atomically."""
    atomic_write_text(path, json_text(data) + "\n")


class DamagedSeriesError(ValueError):
    """series.csv cannot give back the rows a resume keeps (NUL bytes, a torn or missing row)."""


def read_series_rows(path: Path, columns: list[str], n_rows: int) -> list[list[float]]:
    """The first n_rows rows of series.csv, checked: raises DamagedSeriesError naming what is wrong
    (a file copied while it was written can hold a block of NUL bytes in place of rows)."""
    data = path.read_bytes()
    nul = b"\0"
    if nul in data:
        raise DamagedSeriesError(f"{path}: {data.count(nul)} NUL bytes from byte {data.index(nul)} on "
                                 f"(rows lost in a copy or a crash)")
    old = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
    if not old or old[0] != columns:
        raise ValueError(f"{path}: columns {old[0] if old else []} do not match the scene's {columns}")
    rows = old[1: n_rows + 1]
    if len(rows) < n_rows:
        raise DamagedSeriesError(f"{path}: {len(rows)} rows, the checkpoint needs {n_rows}")
    try:
        if any(len(r) != len(columns) for r in rows):
            raise ValueError("a row with the wrong number of fields")
        return [[float(v) for v in r] for r in rows]
    except ValueError as e:
        raise DamagedSeriesError(f"{path}: {e}") from None


class SeriesWriter:
    """series.csv, appended one row per record and flushed (a crash keeps what was written)."""

    def __init__(self, path: Path, columns: list[str], keep_rows: int | None = None,
                 rows: list[list[float]] | None = None):
        """keep_rows: reopen an existing file keeping its first keep_rows rows (a resumed run);
        rows: those rows as given (rebuilt elsewhere) instead of read from the file."""
        self.path, self.columns = path, columns
        self.rows: list[list[float]] = []
        if rows is not None:
            self.rows = [list(map(float, r)) for r in rows]
        elif keep_rows is not None:
            self.rows = read_series_rows(path, columns, keep_rows)
        self._f = open(path, "w", newline="")
        self._w = csv.writer(self._f)
        self._w.writerow(columns)
        for r in self.rows:
            self._w.writerow([f"{v:.10g}" for v in r])
        self._f.flush()

    def append(self, row: dict) -> None:
        values = [row.get(c, float("nan")) for c in self.columns]
        # integers (counts, phase indices) are written as such, floats with 10 digits
        self._w.writerow([f"{v:.10g}" if isinstance(v, float) else v for v in values])
        self._f.flush()
        self.rows.append(values)

    def close(self) -> None:
        self._f.close()

    def array(self, name: str) -> np.ndarray:
        j = self.columns.index(name)
        return np.array([r[j] for r in self.rows], dtype=float)


class RunFolder:
    """The run folder at ``path``: its series (``self.series``), run file (``self.run_file``) and log."""

    LOGGER = "gouge_warp"  # the package's records all go to run.log

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.series: SeriesWriter | None = None
        self.run_file = None
        self._log_handler: logging.Handler | None = None
        self._created = False
        self._preexisting: set[str] | None = None  # None: a resumed run, whose files are never removed
        self._lock = None  # the open run.lock while this process holds it

    # -- one writer at a time -----------------------------------------------------------------------
    def lock(self) -> None:
        """Take the folder's lock (the folder must exist), or raise RunFolderBusyError naming the
        process that holds it. Kept until release() or the end of the process."""
        if fcntl is None or self._lock is not None:
            return
        f = open(self.path / LOCK_NAME, "a+")
        for attempt in range(3):  # (lock_holder's probe holds it for an instant: try again)
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if attempt == 2:
                    who = _holder_of(f)
                    f.close()
                    raise busy_error(self.path, who) from None
                time.sleep(0.1)
            except OSError as exc:  # a filesystem without locks (ENOLCK): run, unguarded, and say so
                logging.getLogger(self.LOGGER).warning("%s: no lock on this filesystem (%s): a second process "
                                                       "writing this folder would not be refused", self.path, exc)
                f.close()
                return
        f.seek(0)
        f.truncate()
        f.write(json.dumps(dict(pid=os.getpid(), host=platform.node(),
                                since=datetime.datetime.now().strftime("%Y-%m-%d %H:%M:%S"),
                                command=" ".join(sys.argv))) + "\n")
        f.flush()
        self._lock = f

    def release(self) -> None:
        """The folder let go: the log handler closed and the lock given back."""
        self.close_log()
        if self._lock is not None:
            self._lock.close()  # (closing the file drops its lock)
            self._lock = None

    # -- a new run ----------------------------------------------------------------------------------
    def claim(self) -> None:
        """Create the folder (or remember what an existing one holds) for a new run, and lock it:
        a folder another process is writing is refused before anything in it changes."""
        created = not self.path.exists()
        self.path.mkdir(parents=True, exist_ok=True)
        preexisting = set() if created else {p.name for p in self.path.iterdir()}
        self.lock()
        self._created, self._preexisting = created, preexisting  # (a run.lock it adds goes with a failure)

    def write_config(self, config: dict) -> None:
        write_json(self.path / "config.json", config)

    def write_series_units(self, units: dict[str, str]) -> None:
        write_json(self.path / "series_units.json", units)

    def write_summary(self, summary: dict) -> None:
        write_json(self.path / "summary.json", summary)

    def create_run_file(self, config: dict, model) -> None:
        from gouge_warp.io.hdf5 import RunFile

        self.run_file = RunFile(self.path / "run.h5", config, overwrite=True)
        self.run_file.write_model(model)

    # -- a resumed run ------------------------------------------------------------------------------
    def reopen_run_file(self, step: int) -> None:
        """run.h5 cut back to the checkpoint's step."""
        from gouge_warp.io.hdf5 import RunFile

        self.run_file = RunFile.reopen(self.path / "run.h5", step)

    # -- both -----------------------------------------------------------------------------------------
    def open_log(self) -> None:
        self._log_handler = logging.FileHandler(self.path / "run.log")
        self._log_handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
        root = logging.getLogger(self.LOGGER)
        root.addHandler(self._log_handler)
        root.setLevel(logging.INFO)

    def close_log(self) -> None:
        if self._log_handler is not None:
            logging.getLogger(self.LOGGER).removeHandler(self._log_handler)
            self._log_handler.close()

    def open_series(self, columns: list[str], keep_rows: int | None = None) -> SeriesWriter:
        """series.csv with these columns; keep_rows: a resumed run's rows up to its checkpoint.
        Where series.csv is damaged, those rows are rebuilt from run.h5's observables (the same
        values, which the file's 10 digits came from), and the log says so."""
        path = self.path / "series.csv"
        try:
            self.series = SeriesWriter(path, columns, keep_rows=keep_rows)
        except DamagedSeriesError as damage:
            rows = self._series_from_run_file(columns, keep_rows)
            if rows is None:
                raise
            logging.getLogger(self.LOGGER).warning("%s; its first %d rows rebuilt from run.h5", damage, keep_rows)
            self.series = SeriesWriter(path, columns, rows=rows)
        return self.series

    def _series_from_run_file(self, columns: list[str], n_rows: int) -> list[list[float]] | None:
        """The first n_rows records of run.h5's observables as series rows (None if it lacks them)."""
        from gouge_warp.io.hdf5 import read_series

        try:
            series = read_series(self.path / "run.h5")
        except (OSError, KeyError):
            return None
        if any(c not in series or len(series[c]["value"]) < n_rows for c in columns):
            return None
        return np.stack([np.asarray(series[c]["value"][:n_rows], float) for c in columns], axis=1).tolist()

    def close(self, quiet: bool = False) -> None:
        """Close run.h5 and series.csv; quiet: after a failure, where a second error must not hide the first."""
        for closer in (self.series.close if self.series else None, self.run_file.close if self.run_file else None):
            if closer is None:
                continue
            try:
                closer()
            except Exception:
                if not quiet:
                    raise

    def remove_own_files(self) -> None:
        """Undo a new run that failed before its first step: the folder, or what this run put in it."""
        if self._preexisting is None:
            return
        self.release()
        if self._created:
            shutil.rmtree(self.path, ignore_errors=True)
            return
        for p in self.path.iterdir():
            if p.name not in self._preexisting:
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
