"""Parameter sweeps: a TOML study file -> one run folder per case -> one summary table + plot.

Study file::

    scene = "brazilian"
    title = "strength against cohesion"
    plot = { x = "c_bond", y = ["diametral_strength_pa"] }    # optional
    [base]            # parameters shared by every case
    platen_velocity = 0.25
    [vary]            # lists; the cases are their product (seed may be one of them)
    c_bond = [50e6, 100e6, 200e6]
    [tie]             # optional: parameters that follow a varied one, e.g. t_bond = c_bond
    t_bond = "c_bond"

``vary.preset`` runs each case from another preset of the scene (the oedometer's system sizes
are presets: reference, grains20, grains40). ``plot.x`` may name a summary value (n_grains).
An oedometer study plots the vertical stress and the damage at fixed strains across the sweep
(``plot.strains``, default 0.02, 0.04, 0.06) and overlays every case's curves.

Cases run on Dask: a LocalCluster on this machine by default (one worker process per GPU when
the device is CUDA, each pinned to its GPU, else one per CPU core; listening on loopback only),
or an existing cluster (``scheduler``: its address, e.g. one started by dask-jobqueue's
SLURMCluster on a cluster's nodes). ``workers=0`` runs the cases one after the other in this
process. Each case's folder holds ``case.json``, the SHA-256 key of its resolved configuration
(run-control settings left out): a case whose folder holds a summary.json made from the same key
is not run again, so an interrupted sweep resumes and a changed study reruns what changed. A case
that stopped at a limit of its own (``max_wall_time_s``, ``max_steps`` in the study's base: a
sweep on a batch queue's time-limited jobs), or whose process was killed after a checkpoint, is
resumed from its newest checkpoint when the sweep runs again, if its folder's config.json is the
same configuration; its row says "stopped" meanwhile. A case that fails is reported in the table
while the others finish. The collected table is written as summary.csv and summary.h5.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import shutil
import tomllib
from pathlib import Path

import numpy as np

from gouge_warp.io.atomic import atomic_write_csv, atomic_write_text

from .study_plots import plot_oedometer_study, plot_study


def load_study(path: Path) -> dict:
    if not path.is_file():
        raise ValueError(f"study file {str(path)!r} does not exist")
    study = tomllib.loads(path.read_text())
    for key in ("scene", "vary"):
        if key not in study:
            raise ValueError(f"study file {path}: missing {key!r}")
    unknown = set(study) - {"scene", "title", "plot", "base", "vary", "tie", "preset"}
    if unknown:
        raise ValueError(f"study file {path}: unknown keys {sorted(unknown)}")
    for k, v in study["vary"].items():
        if not isinstance(v, list) or not v:
            raise ValueError(f"study file {path}: vary.{k} must be a non-empty list")
    return study


def cases(study: dict) -> list[dict]:
    names = list(study["vary"])
    out = []
    for combo in itertools.product(*(study["vary"][n] for n in names)):
        case = dict(study.get("base", {})) | dict(zip(names, combo))
        for target, source in study.get("tie", {}).items():
            case[target] = case[source]
        out.append(case)
    return out


def case_name(case: dict, names: list[str]) -> str:
    return "_".join(f"{n}={case[n]:g}" if isinstance(case[n], float) else f"{n}={case[n]}" for n in names)


# settings that change how a case runs, not what it computes: not part of its key
RUN_CONTROL = ("device", "max_wall_time_s", "max_steps", "checkpoint_every_s", "check_interval", "snapshot_every",
               "vtk")


def case_key(config: dict) -> str:
    """SHA-256 of a case's resolved configuration without its run-control settings."""
    # (sample_file joined the configuration on 2026-12-25: left out while empty, so that a sweep
    # begun before it keeps its keys and resumes)
    physics = {k: v for k, v in sorted(config.items()) if k not in RUN_CONTROL and not (k == "sample_file" and not v)}
    return hashlib.sha256(json.dumps(physics, sort_keys=True, default=str).encode()).hexdigest()


def _finished(run_dir: Path, key: str) -> bool:
    """A case folder holds a finished run of this very configuration."""
    if not (run_dir / "summary.json").exists():
        return False
    marker = run_dir / "case.json"
    if not marker.exists():  # a folder from before case keys: its summary counts, keyed now
        atomic_write_text(marker, json.dumps({"key": key}) + "\n")
        return True
    return json.loads(marker.read_text()).get("key") == key


def _resolved(scene: str, config: dict):
    """The scene class and the resolved configuration of a case (on a worker of a GPU cluster
    the case runs on that worker's GPU, ``cuda:<worker GPU>``)."""
    from gouge_warp.config import resolve
    from gouge_warp.scenarios import scene_class

    cls = scene_class(scene)
    config = dict(config)
    if str(config.get("device", "")).startswith("cuda") and os.environ.get("GOUGE_WARP_WORKER_GPU") is not None:
        config["device"] = f"cuda:{os.environ['GOUGE_WARP_WORKER_GPU']}"
    cfg = resolve(cls.params(), {k: v for k, v in config.items() if k != "preset"}, None, None)
    cfg["preset"] = config.get("preset")
    return cls, cfg


def _fresh(path: Path) -> None:
    from .run_folder import refuse_if_busy

    if path.exists():  # a case that failed or was cut off before, or another configuration: run it whole
        refuse_if_busy(path)  # (another sweep, or a resume by hand, is writing it now: never delete that)
        shutil.rmtree(path)


def folder_key(run_dir: Path, scene: str) -> str | None:
    """The case key of the run a folder holds, from its config.json (None: no readable run):
    the same key as case_key of the configuration that made it."""
    from gouge_warp.scenarios import scene_class

    try:
        saved = json.loads((run_dir / "config.json").read_text())
    except (OSError, ValueError):
        return None
    names = {p.name for p in scene_class(scene).params()} | {"preset"}
    return case_key({k: v for k, v in saved.items() if k in names})


def _resumable(run_dir: Path, scene: str, config: dict) -> bool:
    """The folder holds an unfinished run of this very configuration with a checkpoint to go on
    from (stopped at a limit, or killed after a checkpoint)."""
    from gouge_warp.io.checkpoint import latest_checkpoint

    if not run_dir.is_dir() or (run_dir / "summary.json").exists():
        return False
    if folder_key(run_dir, scene) != case_key(dict(config)):
        return False
    return latest_checkpoint(run_dir) is not None


def _resume_case(scene: str, cfg, path: Path, quiet: bool) -> dict:
    """Continue a stopped case from its newest checkpoint, with this sweep's run control."""
    from gouge_warp.io.checkpoint import latest_checkpoint

    from .runner import RESUME_OVERRIDES, Runner, scene_from_folder

    overrides = {k: cfg[k] for k in RESUME_OVERRIDES if k in cfg}
    runner = Runner(scene_from_folder(path, overrides), progress=False if quiet else None)
    return runner.resume(path, latest_checkpoint(path))


def _outcome(path: Path, config: dict, summary: dict) -> dict:
    """A case's result once its run returned: finished, or stopped at a limit (resumable)."""
    if summary.get("stopped"):
        return {"status": "stopped",
                "error": f"stopped at step {summary.get('steps')} (a limit of its own); run the sweep again "
                         f"to resume it from its checkpoint"}
    return _mark_done(path, config)


def _mark_done(path: Path, config: dict) -> dict:
    # the key a resumed sweep skips this case by: written whole, or a resume could not read it
    atomic_write_text(path / "case.json", json.dumps({"key": case_key(dict(config))}) + "\n")
    return {"status": "ok", "error": ""}


def _failure(exc: BaseException) -> dict:
    return {"status": "failed", "error": f"{type(exc).__name__}: {exc}"[:500]}


def run_case(scene: str, config: dict, run_dir: str, quiet: bool = True) -> dict:
    """Run one case into ``run_dir`` (here or in a Dask worker); returns {status, error}."""
    from gouge_warp.scenarios.runner import run_scene

    cls, cfg = _resolved(scene, config)
    path = Path(run_dir)
    try:
        if _resumable(path, scene, config):
            summary = _resume_case(scene, cfg, path, quiet)
        else:
            _fresh(path)
            summary = run_scene(cls(cfg), path, progress=False if quiet else None)
    except Exception as exc:  # noqa: BLE001 - one case's failure must not lose the others
        return _failure(exc)
    return _outcome(path, config, summary)


def run_case_batch(scene: str, configs: list[dict], run_dirs: list[str], quiet: bool = True) -> list[dict]:
    """Run several cases of one scene as the worlds of one batch (scenarios/batch_run.py), each
    into its own folder; returns each case's {status, error}. A case that cannot be built fails
    alone; the others still run batched."""
    from gouge_warp.scenarios.batch_run import run_batched

    results: list = [None] * len(configs)
    scenes, folders, index = [], [], []
    for k, (config, run_dir) in enumerate(zip(configs, run_dirs)):
        path = Path(run_dir)
        if _resumable(path, scene, config):  # (a stopped member goes on alone from its checkpoint)
            results[k] = run_case(scene, config, run_dir, quiet=quiet)
            continue
        try:
            cls, cfg = _resolved(scene, config)
            member = cls(cfg)
            _fresh(path)
        except Exception as exc:  # noqa: BLE001
            results[k] = _failure(exc)
            continue
        scenes.append(member)
        folders.append(path)
        index.append(k)
    if scenes:
        try:
            outcome = run_batched(scenes, folders, progress=False if quiet else None)
        except Exception as exc:  # noqa: BLE001 - the batch could not be built: every member failed
            outcome = [exc] * len(scenes)
        for k, path, r in zip(index, folders, outcome):
            results[k] = _failure(r) if isinstance(r, BaseException) else _outcome(path, configs[k], r)
    return results


def _pin_worker_gpu(dask_worker) -> None:  # runs once on each worker of a local GPU cluster
    """Worker k runs its cases on GPU k modulo the GPU count: one worker per GPU by default,
    or several sharing each GPU when asked for more workers than there are GPUs."""
    import warp as wp

    count = max(1, wp.get_cuda_device_count())
    os.environ["GOUGE_WARP_WORKER_GPU"] = str(int(dask_worker.name) % count)


def _local_cluster(n_workers: int, gpus: bool):
    """A LocalCluster of single-threaded worker processes, on loopback only, no dashboard."""
    from dask.distributed import Client, LocalCluster

    # The scheduler starts its HTTP server (health and metrics routes) even without a dashboard,
    # on port 8787 unless given an address: a second sweep on the same machine then warned that
    # the port was taken. Port 0 lets the OS pick a free one, on loopback like everything else.
    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None,
                           scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"})
    client = Client(cluster)
    if gpus:
        client.register_worker_callbacks(_pin_worker_gpu)
    return cluster, client


def _groups(n_jobs: int, batch: int) -> list[list[int]]:
    """The jobs' indices in groups of at most ``batch`` (each group one batched world set)."""
    return [list(range(i, min(i + batch, n_jobs))) for i in range(0, n_jobs, batch)]


def _batch_size(batch: int | None, n_jobs: int, n_workers: int, device: str) -> int:
    """Worlds per batch: as asked, else one case per job on the CPU (a CPU core steps one world as
    fast as a batch of it) and, on a GPU, the cases shared evenly over the workers."""
    if batch is not None:
        if not (isinstance(batch, int) and batch >= 1):
            raise ValueError(f"batch must be an integer >= 1 (worlds per batched set), got {batch!r}")
        return batch
    if device.startswith("cuda"):
        return max(1, -(-n_jobs // max(1, n_workers)))
    return 1


def _run_group(jobs: list[tuple[str, dict, str]], quiet: bool = True) -> list[dict]:
    """One task of a sweep: a single case, or several batched."""
    if len(jobs) == 1:
        return [run_case(*jobs[0], quiet=quiet)]
    return run_case_batch(jobs[0][0], [j[1] for j in jobs], [j[2] for j in jobs], quiet=quiet)


def _execute(jobs: list[tuple[str, dict, str]], workers: int | None, scheduler: str | None, device: str,
             quiet: bool, batch: int | None = None) -> list[dict]:
    """Run the jobs (scene, resolved config, folder) and return their results in order."""
    if not jobs:
        return []
    gpus = device.startswith("cuda")
    if workers is None and scheduler is None:
        import warp as wp

        workers = max(1, wp.get_cuda_device_count()) if gpus else (os.cpu_count() or 1)
    n_workers = 1 if workers in (None, 0) else workers
    groups = _groups(len(jobs), _batch_size(batch, len(jobs), n_workers, device))
    if workers == 0 and scheduler is None:
        out: list[dict] = []
        for g in groups:
            out += _run_group([jobs[i] for i in g], quiet=quiet)
        return out
    cluster = None
    if scheduler is not None:
        from dask.distributed import Client

        client = Client(scheduler)
    else:
        cluster, client = _local_cluster(min(workers, len(groups)), gpus)
    try:
        futures = [client.submit(_run_group, [jobs[i] for i in g], quiet=True, pure=False) for g in groups]
        results: list[dict] = []
        for g, future in zip(groups, futures):
            try:
                got = future.result()
            except Exception as exc:  # noqa: BLE001 - a worker lost or a case that could not start
                got = [_failure(exc)] * len(g)
            for i, r in zip(g, got):
                results.append(r)
                print(f"  {Path(jobs[i][2]).name}: {r['status']}", flush=True)
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_sweep(path: Path, out: Path, device: str | None = None, quiet: bool = False,
              preset: str | None = None, workers: int | None = None, scheduler: str | None = None,
              collect_only: bool = False, batch: int | None = None) -> Path:
    """Run every case of the study file ``path`` into ``out``; return the summary table's path.

    workers: local worker processes (None: one per GPU or CPU core; 0: run here, one after the
    other). scheduler: the address of an existing Dask cluster instead of a local one.
    collect_only: run nothing; the table and plots of the cases already finished (the others
    are listed with status "not run"), e.g. of a sweep stopped part-way. batch: cases per batched
    world set (scenarios/batch_run.py; None: one per job on the CPU, the cases shared evenly over
    the workers on a GPU)."""
    return run_study(load_study(path), out, device, quiet, preset, workers, scheduler, collect_only, batch)


def parse_seeds(text: str) -> list[int]:
    """A cohort's seeds: "0..19" (inclusive), "3,7,11", or both ("0..4,10")."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        try:
            if ".." in part:
                lo, hi = (int(v) for v in part.split(".."))
                if hi < lo:
                    raise ValueError
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
        except ValueError:
            raise ValueError(f"seeds must be integers or ranges like 0..19 separated by commas, got {text!r}") from None
    if not seeds or min(seeds) < 0 or max(seeds) > 2**31 - 1:
        raise ValueError(f"seeds must be in [0, 2^31 - 1], got {text!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds repeat a value: {text!r}")
    return seeds


def run_cohort(scene: str, seeds: list[int], out: Path, base: dict, preset: str | None = None,
               device: str | None = None, quiet: bool = False, workers: int | None = None,
               scheduler: str | None = None, batch: int | None = None) -> Path:
    """``gouge-warp run SCENE --seeds 0..19``: one realisation (sample seed) per case, run as a
    sweep (the same folders, keys, resume and Dask cluster), then the cohort's statistics:
    cohort_stats.csv / .json with each summary value's mean, sample standard deviation,
    standard error, extremes and every member, and the mean curve with its standard error
    (cohort_curves.csv / .png). Returns the members' table (summary.csv)."""
    if "seed" in base:
        raise ValueError("give the cohort's seeds with --seeds, not --set seed=...")
    if base.get("sample_file"):
        # (a sample file holds one seed's sample: every other member would be refused for its seed)
        raise ValueError("sample_file holds one sample, and a cohort makes one per seed: leave sample_file out of "
                         "--seeds runs (or run the file's own seed alone)")
    study = dict(scene=scene, title=f"{scene}: cohort of {len(seeds)} realisations", base=dict(base),
                 vary={"seed": list(seeds)}, plot={"x": "seed"})
    table = run_study(study, out, device, quiet, preset, workers, scheduler, batch=batch)
    stats = write_cohort_stats(table, out)
    with open(table) as f:
        done = [out / r["case"] for r in csv.DictReader(f) if r["status"] == "ok"]
    if stats["n_finished"] >= 2:
        cohort_curves(scene, done, out)
    return table


def cohort_stats(rows: list[dict]) -> dict:
    """Statistics over the finished members of a cohort, per numeric summary value."""
    done = [r for r in rows if r.get("status") == "ok"]
    stats = {}
    for key in dict.fromkeys(k for r in done for k in r):
        if key in ("case", "seed", "status", "error"):
            continue
        values = [r.get(key) for r in done]
        try:
            v = np.array([float(x) for x in values])
        except (TypeError, ValueError):
            continue
        v = v[np.isfinite(v)]
        if len(v) == 0:
            continue
        std = float(v.std(ddof=1)) if len(v) > 1 else float("nan")
        stats[key] = dict(n=int(len(v)), mean=float(v.mean()), std=std, sem=std / math.sqrt(len(v)),
                          min=float(v.min()), max=float(v.max()))
    return dict(n_members=len(rows), n_finished=len(done), members=[int(r["seed"]) for r in done],
                failed=[int(r["seed"]) for r in rows if r.get("status") not in ("ok", "stopped")],
                stopped=[int(r["seed"]) for r in rows if r.get("status") == "stopped"], values=stats)


# the curve a cohort's members are averaged along: (x column, y columns, rows kept)
COHORT_CURVES = {
    "brazilian": ("axial_strain", ("sigma_eq", "damage"), None),
    "oedometer": ("vertical_strain", ("vertical_stress", "damage"), None),
    "shear": ("shear_displacement", ("friction", "compaction"), ("phase", 3)),  # the shear phase
}


def cohort_curves(scene: str, member_dirs: list[Path], out: Path, n_points: int = 200) -> Path | None:
    """Each member's series on a common x grid (0 to the smallest last x of the members), and
    the mean and standard error across members at every point: cohort_curves.csv and a figure
    (cohort_curves.png, mean with a +-1 standard-error band over the thin member curves).
    Only the rows where x reaches a new maximum count (x must grow for the interpolation)."""
    if scene not in COHORT_CURVES or len(member_dirs) < 2:
        return None
    xname, ynames, keep = COHORT_CURVES[scene]
    curves = []
    for d in member_dirs:
        data = np.genfromtxt(d / "series.csv", delimiter=",", names=True)
        if keep is not None:
            data = data[data[keep[0]] == keep[1]]
        x = data[xname]
        ok = np.isfinite(x)
        data, x = data[ok], x[ok]
        grows = np.concatenate([[True], x[1:] > np.maximum.accumulate(x)[:-1]])
        curves.append((x[grows], {y: data[y][grows] for y in ynames}))
    top = min(c[0][-1] for c in curves if len(c[0]))
    grid = np.linspace(max(0.0, max(c[0][0] for c in curves)), top, n_points)
    table = {xname: grid}
    for y in ynames:
        ys = np.array([np.interp(grid, c[0], c[1][y]) for c in curves])
        table[f"{y}_mean"] = ys.mean(axis=0)
        table[f"{y}_sem"] = ys.std(axis=0, ddof=1) / math.sqrt(len(curves))
        table[f"_{y}_members"] = ys
    path = out / "cohort_curves.csv"
    cols = [k for k in table if not k.startswith("_")]
    np.savetxt(path, np.column_stack([table[k] for k in cols]), delimiter=",", header=",".join(cols), comments="")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(ynames), figsize=(5 * len(ynames), 4), dpi=120, squeeze=False)
    for ax, y in zip(axes[0], ynames):
        for member in table[f"_{y}_members"]:
            ax.plot(grid, member, color="0.7", lw=0.6)
        m, e = table[f"{y}_mean"], table[f"{y}_sem"]
        ax.fill_between(grid, m - e, m + e, alpha=0.35, label="mean +- standard error")
        ax.plot(grid, m, lw=1.5)
        ax.set_xlabel(xname)
        ax.set_ylabel(y)
        ax.ticklabel_format(axis="both", style="sci", scilimits=(-2, 3))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{scene}: {len(curves)} members")
    fig.tight_layout()
    fig.savefig(out / "cohort_curves.png")
    plt.close(fig)
    return path


def write_cohort_stats(table: Path, out: Path) -> dict:
    from gouge_warp.jsonable import json_text

    with open(table) as f:
        rows = list(csv.DictReader(f))
    stats = cohort_stats(rows)
    atomic_write_text(out / "cohort_stats.json", json_text(stats))
    atomic_write_csv(out / "cohort_stats.csv",
                     [["value", "n", "mean", "std", "sem", "min", "max"]]
                     + [[key, s["n"], s["mean"], s["std"], s["sem"], s["min"], s["max"]]
                        for key, s in stats["values"].items()])
    return stats


def run_study(study: dict, out: Path, device: str | None = None, quiet: bool = False,
              preset: str | None = None, workers: int | None = None, scheduler: str | None = None,
              collect_only: bool = False, batch: int | None = None) -> Path:
    """Run every case of a loaded study (see load_study) into ``out``; return the table's path."""
    from gouge_warp.device import resolve_device
    from gouge_warp.scenarios import scene_class

    if preset is not None:
        study["preset"] = preset
    if workers is not None and not (isinstance(workers, int) and workers >= 0):
        raise ValueError(f"workers must be an integer >= 0 (0: run the cases here), got {workers!r}")
    cls = scene_class(study["scene"])
    names = list(study["vary"])
    all_cases = cases(study)

    def configure(case):
        over = {k: v for k, v in case.items() if k != "preset"} | ({"device": device} if device else {})
        return cls.configure(case.get("preset", study.get("preset")), None, over)

    configs = [configure(case) for case in all_cases]  # validate every case before running any
    out.mkdir(parents=True, exist_ok=True)
    folders = [out / f"case_{i:03d}_{case_name(case, names)}" for i, case in enumerate(all_cases)]
    write_manifest(out, study, [f.name for f in folders])
    keys = [case_key(dict(c)) for c in configs]
    todo = [i for i in range(len(all_cases)) if not _finished(folders[i], keys[i])]
    if collect_only:
        print(f"collecting only: {len(all_cases) - len(todo)} of {len(all_cases)} cases finished; the other "
              f"{len(todo)} are listed as not run", flush=True)
    skipped = set(todo) if collect_only else set()
    todo = [] if collect_only else todo
    resumed = {i for i in todo if _resumable(folders[i], study["scene"], dict(configs[i]))}
    for i in todo:
        if i in resumed:
            print(f"  {folders[i].name}: an unfinished run of this configuration: resuming it from its newest "
                  f"checkpoint", flush=True)
        elif folders[i].exists():
            print(f"  {folders[i].name}: no finished run of this configuration: running it again from the start",
                  flush=True)
    if not collect_only:
        print(f"{len(all_cases) - len(todo)} of {len(all_cases)} cases already finished; running {len(todo)}"
              + (f" ({len(resumed)} resumed)" if resumed else ""), flush=True)
    run_device = resolve_device(configs[0]["device"]) if configs else "cpu"
    results = dict(zip(todo, _execute([(study["scene"], dict(configs[i]), str(folders[i])) for i in todo],
                                      workers, scheduler, run_device, quiet, batch)))
    rows = []
    failed, stopped = [], []
    for i, case in enumerate(all_cases):
        run_dir = folders[i]
        if i in skipped:
            rows.append({"case": run_dir.name} | {n: case[n] for n in names} | {"status": "not run"})
            continue
        result = results.get(i, {"status": "ok"})
        if result["status"] == "stopped":
            print(f"  {run_dir.name}: {result['error']}", flush=True)
            stopped.append(run_dir.name)
            rows.append({"case": run_dir.name} | {n: case[n] for n in names} | {"status": "stopped",
                                                                                 "error": result["error"]})
            continue
        if result["status"] != "ok":
            print(f"  {run_dir.name} failed (its folder keeps run.log and the series so far): {result['error']}",
                  flush=True)
            failed.append(run_dir.name)
            rows.append({"case": run_dir.name} | {n: case[n] for n in names} | {"status": "failed",
                                                                                 "error": result["error"]})
            continue
        summary = json.loads((run_dir / "summary.json").read_text())
        rows.append({"case": run_dir.name} | {n: case[n] for n in names} | {"status": "ok"} | {
            k: v for k, v in summary.items() if not isinstance(v, (dict, list))})
    table = out / "summary.csv"
    columns = list(dict.fromkeys(k for r in rows for k in r))
    write_table_csv(table, rows, columns)
    write_table_h5(out / "summary.h5", rows, columns)
    done = [r for r in rows if r["status"] == "ok"]
    if done:
        plot_study(study, done, out)
        if study["scene"] == "oedometer":
            plot_oedometer_study(study, done, out)
    print(f"summary table: {table}")
    if failed:
        print(f"{len(failed)} of {len(rows)} cases failed: {', '.join(failed)} (see their run.log)")
    if stopped:
        print(f"{len(stopped)} of {len(rows)} cases stopped at a limit before their end: run the same sweep "
              f"again to resume them")
    return table


MANIFEST = "sweep.json"  # the cases a sweep folder is to hold, written before any runs


def write_manifest(out: Path, study: dict, case_folders: list[str]) -> None:
    """sweep.json: the study and its case folders, so `gouge-warp status` can tell the cases not
    yet started from those that never will be (written whole or not at all)."""
    from gouge_warp.io.atomic import atomic_path
    from gouge_warp.jsonable import json_text

    with atomic_path(out / MANIFEST) as tmp:
        Path(tmp).write_text(json_text(dict(study=study, cases=case_folders)))


def write_table_csv(path: Path, rows: list[dict], columns: list[str]) -> None:
    """The summary table as CSV (a missing value or None: an empty cell), written whole or not at
    all: a sweep killed while writing it leaves the last table."""
    extra = {k for r in rows for k in r} - set(columns)
    if extra:  # (a column the caller left out would be lost without a word)
        raise ValueError(f"summary table: rows hold columns not in the table: {sorted(extra)}")
    atomic_write_csv(path, [columns] + [[r.get(c) for c in columns] for r in rows])


def write_table_h5(path: Path, rows: list[dict], columns: list[str]) -> None:
    """The summary table as HDF5: one dataset per column (numbers as float64, the rest as text)."""
    import h5py

    from gouge_warp.io.atomic import atomic_path

    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for c in columns:
                values = [r.get(c) for r in rows]
                numeric = all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values)
                if numeric:
                    f.create_dataset(c, data=np.array([np.nan if v is None else float(v) for v in values]))
                else:
                    f.create_dataset(c, data=np.array(["" if v is None else str(v) for v in values],
                                                      dtype=h5py.string_dtype()))
