"""RunFolder: the files of one run (docs/output.md) and who writes them.

config.json (the resolved configuration), series_units.json and series.csv (one row per
record), run.h5 (model tables, series, snapshots, events; gouge_warp.io.hdf5.RunFile) and
run.log. Snapshots, VTK files and checkpoints are the Runner's. A run that fails before its first
step leaves the folder as it found it: the folder itself is removed if the run created it,
otherwise only the files the run added.
"""

from __future__ import annotations

import csv
import logging
import shutil
from pathlib import Path

import numpy as np

from gouge_warp.io.atomic import atomic_write_text
from gouge_warp.jsonable import json_text


def write_json(path: Path, data: dict) -> None:
    """``data`` as indented JSON (see gouge_warp.jsonable), written atomically."""
    atomic_write_text(path, json_text(data) + "\n")


class SeriesWriter:
    """series.csv, appended one row per record and flushed (a crash keeps what was written)."""

    def __init__(self, path: Path, columns: list[str], keep_rows: int | None = None):
        """keep_rows: reopen an existing file keeping its first keep_rows rows (a resumed run)."""
        self.path, self.columns = path, columns
        self.rows: list[list[float]] = []
        if keep_rows is not None:
            with open(path, newline="") as f:
                old = list(csv.reader(f))
            if old[0] != columns:
                raise ValueError(f"{path}: columns {old[0]} do not match the scene's {columns}")
            self.rows = [[float(v) for v in r] for r in old[1: keep_rows + 1]]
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

    # -- a new run ----------------------------------------------------------------------------------
    def claim(self) -> None:
        """Create the folder (or remember what an existing one holds) for a new run."""
        self._created = not self.path.exists()
        self.path.mkdir(parents=True, exist_ok=True)
        self._preexisting = set() if self._created else {p.name for p in self.path.iterdir()}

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
        """series.csv with these columns; keep_rows: a resumed run's rows up to its checkpoint."""
        self.series = SeriesWriter(self.path / "series.csv", columns, keep_rows=keep_rows)
        return self.series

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
        self.close_log()
        if self._created:
            shutil.rmtree(self.path, ignore_errors=True)
            return
        for p in self.path.iterdir():
            if p.name not in self._preexisting:
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
