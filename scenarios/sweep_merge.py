"""`gouge-warp merge STUDY --out DEST SOURCE ...`: one table (and its plots) from several sweeps.

A cohort grows by sweeps: twenty realisations of four sizes are rarely one run, and the seeds
added later (or a size run on another machine) land in folders of their own. Their statistics
mean something only over the whole set, so the summary.csv tables of those sweeps are joined
here into one, with the same products a single sweep writes (summary.csv, summary.h5, study.png
and, for a size cohort, cohort.json with the Weibull fit), drawn by the study file's plot
settings.

What is refused, because it would bias the statistics silently:
* the same case (the same values of the study's varied parameters) in two sources: one
  realisation counted twice;
* a source whose table lacks one of the study's varied parameters: rows that cannot be told
  apart.
A source folder that is itself a merge keeps its merged_from.json inside the new one, so a
cohort grown in place by merge after merge still names every sweep its rows came from.
Rows that did not finish (failed, stopped, not run) stay in the table with their status and are
left out of the plots and fits, as in a sweep. Nothing is run; besides the tables, only an
oedometer study's figures read each case's series.csv, in the case folders beside each source's
table (left out, saying so, where those folders are not there).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from gouge_warp.io.atomic import atomic_path
from gouge_warp.jsonable import json_text

from .study_plots import plot_oedometer_study, plot_study
from .sweep import load_study, write_table_csv, write_table_h5

MERGE_RECORD = "merged_from.json"  # which tables the merged one holds, and how many rows of each


def _value(text: str):
    """A summary.csv cell as the sweep wrote it: an int, a float, None for an empty cell, or text."""
    if text == "":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _table(source: Path) -> Path:
    table = source / "summary.csv" if source.is_dir() else source
    if not table.is_file():
        raise ValueError(f"merge source {str(source)!r}: no summary.csv (a sweep's --out folder, or its table)")
    return table


def read_rows(source: Path) -> list[dict]:
    with open(_table(source), newline="") as f:
        return [{k: _value(v) for k, v in row.items()} for row in csv.DictReader(f)]


def merge(study_path: Path, sources: list[Path], out: Path) -> Path:
    """Join the summary tables of ``sources`` (sweep folders or summary.csv files) of the study in
    ``study_path`` into ``out``: summary.csv, summary.h5, the study's plots and merged_from.json.
    Returns the table's path. Every source is read before anything is written, so ``out`` may be
    one of them."""
    study = load_study(study_path)
    names = list(study["vary"])
    if not sources:
        raise ValueError("merge: name at least one source (a sweep's --out folder or its summary.csv)")
    rows, record, seen, case_dirs = [], [], {}, {}
    for source in sources:
        part = read_rows(source)
        folder = source if source.is_dir() else source.parent  # (where its case folders are)
        columns = set(part[0]) if part else set()
        missing = [n for n in names if n not in columns]
        if part and missing:
            raise ValueError(f"merge source {str(source)!r}: its table has no column {missing[0]!r}, one of "
                             f"the study's varied parameters ({', '.join(names)})")
        for row in part:
            key = tuple(row[n] for n in names)
            if key in seen:
                case = ", ".join(f"{n} = {v}" for n, v in zip(names, key))
                raise ValueError(f"merge: the case {case} is in {seen[key]!r} and in {str(source)!r}; a "
                                 f"realisation counted twice would bias the statistics (leave one source out)")
            seen[key] = str(source)
            case_dirs[str(row.get("case"))] = folder / str(row.get("case"))
        rows += part
        entry = dict(source=str(source), rows=len(part), finished=sum(r.get("status") == "ok" for r in part))
        earlier = folder / MERGE_RECORD
        if source.is_dir() and earlier.is_file():
            # a folder grown by earlier merges: its own record goes with it, so the sweeps its
            # rows came from stay named when the folder is merged again (into itself, often)
            entry["merged_from"] = json.loads(earlier.read_text())
        record.append(entry)
    out.mkdir(parents=True, exist_ok=True)
    columns = list(dict.fromkeys(k for r in rows for k in r))
    table = out / "summary.csv"
    write_table_csv(table, rows, columns)
    write_table_h5(out / "summary.h5", rows, columns)
    done = [r for r in rows if r.get("status") == "ok"]
    if done:
        plot_study(study, done, out)
        if study["scene"] == "oedometer":
            # (its figures read each case's series: drawn only where every case folder is at hand)
            missing = [r["case"] for r in done if not (case_dirs[str(r["case"])] / "series.csv").is_file()]
            if missing:
                print(f"merge: no study_strains/study_curves figures: {len(missing)} case folders are not beside "
                      f"their tables (e.g. {missing[0]})")
            else:
                plot_oedometer_study(study, done, out, case_dirs)
    with atomic_path(out / MERGE_RECORD) as tmp:
        Path(tmp).write_text(json_text(dict(study=str(study_path), sources=record, rows=len(rows),
                                            finished=len(done))))
    return table
