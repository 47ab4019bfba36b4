"""`gouge-warp status DIR`: how far a run has got, from its folder alone (nothing is stepped).

What a user of a long run asks: is it finished, stopped (and how to continue it), failed, or
still going; how far it got (its last record, and the fraction of the distance or strain it runs
to); which checkpoint a resume would start from. Everything is
read from the files the Runner writes: summary.json (a finished run), run.log (each segment's
start line and its end: "stopped at ...", "run failed ...", "finished"), series.csv with
series_units.json, config.json and checkpoints/. Whether a process is writing the folder now
comes from its run.lock (scenarios/run_folder.py): held, the run is running (by that pid and
host); a lock file that nobody holds after a start with no end line means the run was killed or
its machine lost. Runs from before run.lock existed say "running or killed" there.
"""

from __future__ import annotations

import csv
import datetime as dt
import json
import re
import time
from pathlib import Path

from gouge_warp.io.checkpoint import list_checkpoints

from .run_folder import LOCK_NAME, lock_holder

# run.log's lines, as the Runner writes them (scenarios/run_folder.py's format)
STAMP = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) (?:INFO|WARNING|ERROR) (.*)$")
RUN_FAILED = re.compile(r"run failed at step (\d+)")
# (the wall-time limit, the step limit or, since 2026-12-18, a stop request: Ctrl-C or SIGTERM)
STOP = re.compile(r"stopped at ((?:the wall-time limit|the step limit|a stop request) .*) at step (\d+), "
                  r"t = ([0-9.eE+-]+) s")
FAILED = re.compile(r"^\S*(Error|Exception): .* at step (\d+)")  # the traceback's last line
RESUMED = re.compile(r"resumed from \S+ at step (\d+)(?: on (.+))?")  # (the device since 3aafbd0)


def _time(stamp: str) -> dt.datetime:
    return dt.datetime.strptime(stamp, "%Y-%m-%d %H:%M:%S,%f")


def log_segments(log: str) -> list[dict]:
    """A run's segments (the run, then each resume) from the text of its run.log: start, end (the
    last line logged), first step; and how it ended, where it did: ``end_step`` with
    ``stopped_at`` (the stop's reason) and ``end_time_s``, or ``failed_line`` / ``error``."""
    out: list[dict] = []
    for line in log.splitlines():
        m = STAMP.match(line)
        f = FAILED.match(line)
        if f and out and "end_step" not in out[-1]:  # a segment that stopped on an error
            out[-1]["end_step"], out[-1]["error"] = int(f.group(2)), line[:300]
            continue
        if not m:
            continue
        when, text = _time(m.group(1)), m.group(2)
        r = RESUMED.search(text)
        if text.startswith("scene ") and (not out or "end_step" in out[-1]):
            out.append(dict(start=when, first_step=0, scene=json.loads(text.split(": ", 1)[1])))
            if out[-1]["scene"].get("device"):
                out[-1]["device"] = out[-1]["scene"]["device"]
        elif r:
            out.append(dict(start=when, first_step=int(r.group(1))))
            if r.group(2):
                out[-1]["device"] = r.group(2)
        if out:
            out[-1]["end"] = when
            st = STOP.search(text)
            fail = RUN_FAILED.search(text)
            if fail and "end_step" not in out[-1]:  # (the Runner's own line: timed, unlike the traceback)
                out[-1]["end_step"], out[-1]["failed_line"] = int(fail.group(1)), text[:300]
            if st and "end_step" not in out[-1]:
                out[-1] |= dict(end_step=int(st.group(2)), end_time_s=float(st.group(3)), stopped_at=st.group(1))
    return out


def _last_row(path: Path) -> dict | None:
    if not path.exists():
        return None
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if len(rows) < 2:
        return None
    header, last = rows[0], rows[-1]
    if len(last) != len(header):  # a row cut by a crash: the one before it
        last = rows[-2] if len(rows) > 2 else None
    return dict(zip(header, last)) if last else None


def describe(run_dir: str | Path) -> dict:
    """The state of the run in ``run_dir`` as a dict (see the module docstring)."""
    run = Path(run_dir)
    if not (run / "config.json").exists():
        raise FileNotFoundError(f"{run} is not a run folder (no config.json)")
    config = json.loads((run / "config.json").read_text())
    out: dict = dict(run=str(run), scene=config.get("scene"), preset=config.get("preset"))
    segments = log_segments((run / "run.log").read_text()) if (run / "run.log").exists() else []
    out["segments"] = len(segments)
    last = segments[-1] if segments else {}
    if "stopped_at" in last:
        # (the logged command names the folder where it ran; this one may have moved since)
        end = dict(state="stopped", why=last["stopped_at"], step=last["end_step"], time_s=last["end_time_s"],
                   resume=f"gouge-warp resume {run}", at=f"{last['end']:%Y-%m-%d %H:%M:%S}")
    elif "end_step" in last:
        end = dict(state="failed", step=last["end_step"], at=f"{last['end']:%Y-%m-%d %H:%M:%S}")
    else:
        end = None
    if (run / "summary.json").exists():
        summary = json.loads((run / "summary.json").read_text())
        out.update(state="finished", steps=summary.get("steps"), wall_time_s=summary.get("wall_time_s"),
                   end_reason=summary.get("end_reason"))
    elif (holder := lock_holder(run)) is not None:
        # (before a resume's first log line its log still ends with the last segment's stop)
        out.update(state="running", holder=holder)
    elif end is not None:
        out.update(end)
    elif not segments:
        out["state"] = "not started"
    else:
        out["state"] = "killed" if (run / LOCK_NAME).exists() else "running or killed"
    row = _last_row(run / "series.csv")
    units = json.loads((run / "series_units.json").read_text()) if (run / "series_units.json").exists() else {}
    out["last_record"] = {k: (v, units.get(k, "")) for k, v in row.items()} if row else None
    try:
        from gouge_warp.scenarios import scene_class

        scene = scene_class(out["scene"])
        column = scene.progress_column
    except (ImportError, ValueError):
        scene = column = None
    if (run / "series.csv").exists():
        out["last_record_age_s"] = time.time() - (run / "series.csv").stat().st_mtime
    if out["state"] != "finished" and column and row and column[0] in row and config.get(column[1]):
        try:
            end = scene.progress_target(config, run / "series.csv")
            value = float(row[column[0]])
            out["progress"] = dict(column=column[0], value=value, parameter=column[1], **end,
                                   fraction=value / end["target"])
        except (TypeError, ValueError):
            pass
    ckpts = list_checkpoints(run)
    if ckpts:
        newest = ckpts[-1]
        out["checkpoint"] = dict(name=newest.name, step=int(newest.stem.split("_")[1]),
                                 age_s=time.time() - newest.stat().st_mtime)
    if out["state"] != "finished" and "progress" in out and len(ckpts) >= 2:
        rate = _rate(ckpts[-2], ckpts[-1], run / "series.csv", out["progress"])
        if rate is not None:
            out["rate"] = rate
    return out


def checkpoint_clock(path: Path) -> tuple[int, float, int] | None:
    """(step, the run's wall time so far in s, series rows) a checkpoint was written at, from its
    attributes alone; None for a checkpoint without them (or unreadable)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            extra = json.loads(f.attrs["extra_json"])
            return int(f.attrs["step"]), float(extra["wall_time_before_s"]), int(extra["series_rows"])
    except (OSError, KeyError, ValueError):
        return None


def _rate(older: Path, newer: Path, series: Path, progress: dict) -> dict | None:
    """How fast the run went between its two newest checkpoints, in steps and in progress per
    second of its own wall time (the segments' time, not the calendar's: a stopped run's pause
    does not count; a segment's build does), and, at that rate, the wall time its target is away. None when the two
    cannot tell (the same wall time, or rows the series lacks)."""
    a, b = checkpoint_clock(older), checkpoint_clock(newer)
    if a is None or b is None or b[1] <= a[1] or b[0] <= a[0]:
        return None
    with open(series, newline="") as f:
        rows = list(csv.DictReader(f))
    if not (0 < a[2] <= len(rows) and 0 < b[2] <= len(rows)):
        return None
    try:
        pa, pb = (float(rows[n - 1][progress["column"]]) for n in (a[2], b[2]))
    except (KeyError, TypeError, ValueError):  # (a row without that column, or cut short)
        return None
    wall = b[1] - a[1]
    out = dict(between_steps=[a[0], b[0]], steps_per_s=(b[0] - a[0]) / wall, progress_per_s=(pb - pa) / wall)
    if pb > pa:  # (no progress between them: an earlier phase, no estimate)
        out["remaining_wall_s"] = (progress["target"] - progress["value"]) / out["progress_per_s"]
    return out


def is_sweep_folder(path: str | Path) -> bool:
    """A sweep's or a cohort's folder: its sweep.json, or (a sweep from before sweep.json) case
    folders with run folders in them, and no config.json of its own."""
    path = Path(path)
    if (path / "config.json").exists() or not path.is_dir():
        return False
    return (path / "sweep.json").exists() or any(path.glob("case_*/config.json"))


def describe_sweep(sweep_dir: str | Path) -> dict:
    """The state of every case of the sweep (or cohort) in ``sweep_dir``: finished, running,
    stopped, failed, killed or not started, with the progress of the unfinished ones."""
    sweep = Path(sweep_dir)
    manifest = json.loads((sweep / "sweep.json").read_text()) if (sweep / "sweep.json").exists() else {}
    names = manifest.get("cases") or sorted(p.parent.name for p in sweep.glob("case_*/config.json"))
    failed_rows = {}
    if (sweep / "summary.csv").exists():  # (the last collection's verdicts: a failed case says why)
        with open(sweep / "summary.csv", newline="") as f:
            failed_rows = {r["case"]: r.get("error", "") for r in csv.DictReader(f) if r.get("status") == "failed"}
    cases = []
    for name in names:
        folder = sweep / name
        if not (folder / "config.json").exists():
            case = dict(case=name, state="not started")
        else:
            one = describe(folder)
            case = dict(case=name, state=one["state"])
            for key in ("progress", "holder", "wall_time_s", "end_reason"):
                if key in one:
                    case[key] = one[key]
        if case["state"] not in ("finished", "running") and name in failed_rows:  # (a rerun may be on it now)
            case["state"] = "failed"
            case["error"] = failed_rows[name]
        cases.append(case)
    counts: dict = {}
    for c in cases:
        counts[c["state"]] = counts.get(c["state"], 0) + 1
    done = [c["wall_time_s"] for c in cases if c["state"] == "finished" and c.get("wall_time_s") is not None]
    study = manifest.get("study", {})
    out = dict(sweep=str(sweep), scene=study.get("scene"), title=study.get("title"), n_cases=len(cases),
               planned_known=bool(manifest), counts=counts, cases=cases,
               table=(sweep / "summary.csv").exists())
    if done:
        out["finished_run_time_s"] = dict(total=float(sum(done)), mean=float(sum(done) / len(done)))
    return out


def format_sweep_status(s: dict) -> str:
    what = f"{s['scene']} " if s.get("scene") else ""
    lines = [f"{s['sweep']}: {what}sweep of {s['n_cases']} cases"
             + ("" if s["planned_known"] else " (the case folders found; no sweep.json says how many were planned)")]
    order = ("finished", "running", "stopped", "failed", "killed", "running or killed", "not started")
    lines.append("  " + ", ".join(f"{k} {s['counts'][k]}" for k in order if k in s["counts"]))
    for c in s["cases"]:
        if c["state"] in ("finished", "not started"):
            continue
        line = f"  {c['state']}: {c['case']}"
        if h := c.get("holder"):
            line += f" (pid {h.get('pid', '?')} on {h.get('host', '?')})"
        if p := c.get("progress"):
            line += (f", {p['column']} {p['value']:.4g} of {p['target']:.4g} ({p['of']}"
                     + (" or sooner" if p["sooner"] and p["of"] == p["parameter"] else "") + f"), {100 * p['fraction']:.1f} %")
        if c.get("error"):
            line += f": {c['error']}"
        lines.append(line)
    if t := s.get("finished_run_time_s"):
        lines.append(f"  finished cases' run time: {_duration(t['total'])} in all, {_duration(t['mean'])} each on average")
    if any(c["state"] in ("stopped", "killed") for c in s["cases"]):
        lines.append("  running the same sweep again resumes the stopped and killed cases from their checkpoints")
    return "\n".join(lines)


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def format_status(s: dict) -> str:
    lines = [f"{s['run']}: {s['scene']} ({s.get('preset') or 'default'} preset), {s['state']}"]
    if s["state"] == "finished":
        lines.append(f"  {s.get('steps')} steps in {s.get('wall_time_s', 0):.0f} s"
                     + (f", ended by {s['end_reason']}" if s.get("end_reason") else ""))
    elif s["state"] == "stopped":
        lines.append(f"  at {s['why']}, step {s['step']}, t = {s['time_s']:.6g} s ({s['at']})")
        lines.append(f"  continue with: {s['resume']}")
    elif s["state"] == "failed":
        lines.append(f"  in the chunk after step {s['step']} ({s['at']}); run.log says why")
    elif s["state"] == "running" and (h := s.get("holder")):
        lines.append(f"  by pid {h.get('pid', '?')} on {h.get('host', '?')} since {h.get('since', '?')}")
    elif s["state"] == "killed":
        lines.append(f"  no process holds the folder and run.log has no end: killed, or its machine lost; "
                     f"continue from the newest checkpoint with: gouge-warp resume {s['run']}")
    if p := s.get("progress"):
        lines.append(f"  progress: {p['column']} {p['value']:.4g} of {p['target']:.4g} ({p['of']}), "
                     f"{100 * p['fraction']:.1f} %" + (f"; {p['note']}" if p.get("note") else ""))
    if r := s.get("rate"):
        line = (f"  rate: {r['steps_per_s']:.4g} steps/s of run time between the checkpoints at steps "
                f"{r['between_steps'][0]} and {r['between_steps'][1]}")
        if "remaining_wall_s" in r:
            line += f"; at that rate the target is {_duration(r['remaining_wall_s'])} of run time away"
        lines.append(line)
    if c := s.get("checkpoint"):
        lines.append(f"  newest checkpoint: {c['name']} (step {c['step']}, written {c['age_s'] / 60:.0f} min ago)")
    lines.append(f"  segments: {s['segments']}")
    if r := s.get("last_record"):
        age = s.get("last_record_age_s")
        lines.append(f"  last record{f' (written {age / 60:.0f} min ago)' if age is not None else ''}: "
                     + ", ".join(f"{k} = {v}{' ' + u if u not in ('', '1', '-') else ''}" for k, (v, u) in r.items()))
    return "\n".join(lines)
