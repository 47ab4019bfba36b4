"""`gouge-warp status DIR`: how far a run has got, from its folder alone (nothing is stepped).

What a user of a long run asks: is it finished, stopped (and how to continue it), failed, or
still going; how far it got (its last record, and the fraction of the distance or strain it runs
to); which checkpoint a resume would start from; which devices made its segments. Everything is
read from the files the Runner writes: summary.json (a finished run), run.log (each segment's
start line and its end: "stopped at ...", "run failed ...", "finished"), series.csv with
series_units.json, config.json and checkpoints/. A run whose log has no end line after its last
start is still running, or was killed (the newest checkpoint's age tells which is likelier).
"""

from __future__ import annotations

import csv
import json
import re
import time
from pathlib import Path

_START = re.compile(r"^(\S+ \S+) INFO (scene \w+:|resumed from (\S+) at step (\d+))")
_STOP = re.compile(r"^(\S+ \S+) INFO stopped at (.*?) at step (\d+), t = (\S+) s; continue with: (.*)$")
_FAILED = re.compile(r"^(\S+ \S+) ERROR run failed at step (\d+)")
_DEVICE = re.compile(r'"device": "([^"]+)"')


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
    log = (run / "run.log").read_text().splitlines() if (run / "run.log").exists() else []
    segments, end = [], None
    for line in log:
        if m := _START.match(line):
            dev = _DEVICE.search(line)
            segments.append(dict(started=m.group(1), device=dev.group(1) if dev else None,
                                 from_step=int(m.group(4)) if m.group(4) else 0))
            end = None
        elif m := _STOP.match(line):
            # (the logged command names the folder where it ran; this one may have moved since)
            end = dict(state="stopped", why=m.group(2), step=int(m.group(3)), time_s=float(m.group(4)),
                       resume=f"gouge-warp resume {run}", at=m.group(1))
        elif m := _FAILED.match(line):
            end = dict(state="failed", step=int(m.group(2)), at=m.group(1))
    out["segments"] = len(segments)
    if (run / "summary.json").exists():
        summary = json.loads((run / "summary.json").read_text())
        out.update(state="finished", steps=summary.get("steps"), wall_time_s=summary.get("wall_time_s"),
                   end_reason=summary.get("end_reason"))
    elif end is not None:
        out.update(end)
    else:
        out["state"] = "running or killed" if segments else "not started"
    row = _last_row(run / "series.csv")
    units = json.loads((run / "series_units.json").read_text()) if (run / "series_units.json").exists() else {}
    out["last_record"] = {k: (v, units.get(k, "")) for k, v in row.items()} if row else None
    try:
        from gouge_warp.scenarios import scene_class

        column = scene_class(out["scene"]).progress_column
    except (ImportError, ValueError):
        column = None
    if (run / "series.csv").exists():
        out["last_record_age_s"] = time.time() - (run / "series.csv").stat().st_mtime
    if out["state"] != "finished" and column and row and column[0] in row and config.get(column[1]):
        try:
            out["progress"] = dict(column=column[0], value=float(row[column[0]]), target=float(config[column[1]]),
                                   parameter=column[1], fraction=float(row[column[0]]) / float(config[column[1]]))
        except ValueError:
            pass
    ckpts = sorted((run / "checkpoints").glob("ckpt_*.h5")) if (run / "checkpoints").exists() else []
    if ckpts:
        newest = ckpts[-1]
        out["checkpoint"] = dict(name=newest.name, step=int(newest.stem.split("_")[1]),
                                 age_s=time.time() - newest.stat().st_mtime)
    return out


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
    if p := s.get("progress"):
        lines.append(f"  progress: {p['column']} {p['value']:.4g} of {p['target']:.4g} ({p['parameter']}), "
                     f"{100 * p['fraction']:.1f} %")
    if c := s.get("checkpoint"):
        lines.append(f"  newest checkpoint: {c['name']} (step {c['step']}, written {c['age_s'] / 60:.0f} min ago)")
    lines.append(f"  segments: {s['segments']}")
    if r := s.get("last_record"):
        age = s.get("last_record_age_s")
        lines.append(f"  last record{f' (written {age / 60:.0f} min ago)' if age is not None else ''}: "
                     + ", ".join(f"{k} = {v}{' ' + u if u not in ('', '1', '-') else ''}" for k, (v, u) in r.items()))
    return "\n".join(lines)
