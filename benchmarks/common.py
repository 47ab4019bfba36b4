"""Shared pieces of the benchmarks: scenes, timing records, the results files."""

from __future__ import annotations

import datetime as _dt
import json
import os
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"


def git_commit() -> str:
    from gouge_warp.provenance import code_commit

    return code_commit() or "unknown"


def append_records(name: str, records: list[dict]) -> Path:
    """Append records to benchmarks/results/<name>.json (a JSON list), atomically."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    old = json.loads(path.read_text()) if path.exists() else []
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(old + records, indent=1) + "\n")
    os.replace(tmp, path)
    return path


def save_records(name: str, records: list[dict], no_save: bool = False) -> int:
    """Append the records to benchmarks/results/<name>.json unless ``no_save``; the exit status 0."""
    if not no_save:
        print("records appended to", append_records(name, records))
    return 0


def base_record(benchmark: str, device_desc: str) -> dict:
    # the load average tells whether other jobs shared the machine's cores during the run
    return dict(benchmark=benchmark, device=device_desc, commit=git_commit(),
                date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                command=" ".join(["python benchmarks/" + Path(sys.argv[0]).name] + sys.argv[1:]),
                load_average_1min=os.getloadavg()[0], cpu_count=os.cpu_count())


def hexagon_packing(builder_cls, n: int, r: float, seed: int = 0, periodic: bool = False, wall_speed: float = 0.0,
                    density: float = 2700.0):
    """A dense random packing of n regular hexagons (circumradius r, m) between a bottom and a top
    wall (top moving down at wall_speed, m/s), with side walls or periodic in x.

    Hexagons sit on a triangular lattice (pitch 1.9 r, flats facing their neighbours, so they
    start without overlap at a solid fraction of 0.83) with +-2 degree orientation noise and
    random velocities of about 2 m/s, so that they collide within a few hundred steps and stay
    pressed together by the top wall. Returns (builder, height).
    """
    rng = np.random.default_rng(seed)
    pitch = 1.9 * r
    cols = max(2, int(round(np.sqrt(2.0 * n))))  # about twice as wide as high
    rows = int(np.ceil(n / cols))
    # odd rows are shifted by half a pitch: a walled box needs that half pitch more
    width = cols * pitch if periodic else (cols + 0.5) * pitch
    height = rows * pitch * np.sqrt(3) / 2 + pitch
    b = builder_cls(periodic_x=(0.0, width) if periodic else None)
    k = 0
    polygons, velocities = [], []  # (drawn body by body: the random stream of the one-by-one build)
    for j in range(rows):
        for i in range(cols):
            if k == n:
                break
            cx = (i + 0.5 + 0.5 * (j % 2)) * pitch
            cy = (j + 0.5) * pitch * np.sqrt(3) / 2 + 0.5 * pitch
            a = np.pi / 6 + rng.uniform(-1, 1) * np.radians(2) + np.pi / 3 * np.arange(6)
            polygons.append(np.stack([cx + r * np.cos(a), cy + r * np.sin(a)], 1))
            velocities.append(rng.normal(0, 2.0, 2))
            k += 1
    b.add_bodies(np.stack(polygons), density=density, velocity=np.stack(velocities))
    t = 2 * r
    span = width if periodic else width + 2 * t
    x0 = 0.0 if periodic else -t
    plate = lambda y0, y1: np.array([[x0, y0], [x0 + span, y0], [x0 + span, y1], [x0, y1]])  # noqa: E731
    b.add_wall(plate(-t, 0.0), name="bottom", periodic_span=periodic)
    b.add_wall(plate(height, height + t), motion="velocity", velocity=(0.0, -wall_speed), name="top",
               periodic_span=periodic)
    if not periodic:
        b.add_wall(np.array([[-t, 0], [0, 0], [0, height], [-t, height]]), name="left")
        b.add_wall(np.array([[width, 0], [width + t, 0], [width + t, height], [width, height]]), name="right")
    b.set_domain(x0 - t, -2 * t, x0 + span + t, height + 2 * t)
    return b, height


def stage_scene(scene: str, n: int = 1000, preset: str | None = None, device: str = "cpu",
                cell_capacity: int | None = None, run_dir: str | None = None):
    """The case that the stage benchmarks replay: "packing", throughput.py's hexagons (n bodies,
    unbonded, pressed by a wall), "bonded", its loaded bonded packing (n bodies), or
    "brazilian", the disc as its scene builds it (bonded; the platens not yet loading it). ``cell_capacity``: the packing's grid cell capacity (None: the
    default). With ``run_dir`` (a run folder: any scene), the run's scene in the state of its
    newest checkpoint, as ``gouge-warp resume`` would continue it (``scene`` is then ignored).
    Returns (model, sim, state, control), not yet stepped."""
    if run_dir is not None:
        return restored_run(run_dir, device)
    from gouge_warp.laws import ContactLaw
    from gouge_warp.model import ContactOptions, ModelBuilder
    from gouge_warp.simulator import Simulator

    if scene == "bonded":  # throughput.py's loaded bonded packing (n bodies)
        from throughput import BONDED_LAW, R

        model = bonded_packing(ModelBuilder, n, R, seed=1)[0].finalize(ContactLaw(**BONDED_LAW), device=device)
        sim = Simulator(model, dt_safety=0.5, check_interval=500)
        return model, sim, model.state(), model.control()
    if scene == "packing":
        from throughput import R

        builder, _ = hexagon_packing(ModelBuilder, n, R, seed=1, periodic=False, wall_speed=2.0)
        model = builder.finalize(ContactLaw(k_n=1e15, k_t=1e15, mu_p=0.5, gamma=0.3), device=device,
                                 options=ContactOptions(cell_capacity=cell_capacity))
        sim = Simulator(model, dt_safety=0.5, check_interval=500)
        return model, sim, model.state(), model.control()
    from gouge_warp.scenarios.brazilian import BrazilianScene
    from gouge_warp.scenarios.runner import Runner

    s = BrazilianScene(BrazilianScene.configure(preset, None, {"device": device, "vtk": False}))
    Runner(s, progress=False).build()
    return s.model, s.sim, s.state, s.control


def restored_scene(run_dir: str, device: str = "cpu"):
    """The scene of the run folder ``run_dir`` at its newest checkpoint, on ``device``, built as
    ``gouge-warp resume`` builds it; nothing is written to the folder."""
    from gouge_warp.io.checkpoint import latest_checkpoint
    from gouge_warp.scenarios.runner import Runner, scene_from_folder

    ckpt = latest_checkpoint(run_dir)
    if ckpt is None:
        raise SystemExit(f"{run_dir}: no valid checkpoint to start from")
    s = scene_from_folder(Path(run_dir), {"device": device, "vtk": False})
    Runner(s, progress=False).restore_from(run_dir, ckpt)
    print(f"{run_dir}: {s.name} at step {s.steps} ({ckpt.name})", flush=True)
    return s


def restored_run(run_dir: str, device: str = "cpu"):
    """(model, sim, state, control) of restored_scene(run_dir, device)."""
    s = restored_scene(run_dir, device)
    return s.model, s.sim, s.state, s.control


def stage_commands(model, sim, state, control, law_bound: bool = False) -> dict:
    """Each stage's recorded launches of one step, by stage name (replayed by the stage
    benchmarks). The kernels of the batched worlds read dt from the Simulator's device array;
    older trees (compared through PYTHONPATH) take the float. ``law_bound`` adds "law without
    atomics", the law with its force scatter compiled out: the most a per-body gather could
    save (#14), since a gather must still read and add what the atomics add."""
    from gouge_warp.kernels import broadphase, contact_law, integrate, narrowphase

    dt = sim._dt_array(sim.dt) if hasattr(sim, "_dt_array") else sim.dt
    stages = {"broadphase": broadphase.launch(model, state, True),
              "narrowphase": narrowphase.launch(model, state, True),
              "law": contact_law.launch(model, state, dt, True),
              "integrate": integrate.launch(model, state, control, dt, True)}
    if law_bound:
        stages["law without atomics"] = contact_law.launch(model, state, dt, True, scatter=False)
    return stages


def bonded_packing(builder_cls, n: int, r: float, grain_size: int = 40, seed: int = 0,
                   strain_rate: float = 5e3, density: float = 2700.0):
    """A loaded packing of n bonded hexagonal subgrains: the bonded case of the throughput
    benchmark (#14's "packing of 1e6 bonded subgrains").

    The hexagons (circumradius r, m) tile a slab edge to edge, as the Voronoi subgrains of a
    grain do. They are grouped into grains of about ``grain_size`` hexagons (the Voronoi cells
    of random grain seeds on the lattice); neighbours of the same grain are declared bonded,
    neighbours of different grains meet at a free contact of zero gap. Fixed walls close the
    slab on three sides and the top wall moves down; every body starts with the velocity of a
    uniform vertical compression at ``strain_rate`` (1/s), the top wall with the one of its
    height, so that from the first step every bond and every grain contact is loaded, not only
    the layers next to the moving wall, and the load after a given time is the same at every n
    (at the default, a strain of about 1e-3, some 40 MPa, after the 3000 steps of a
    throughput measurement).

    Built with numpy (no per-body geometry beyond add_body), so that 1e6 bodies take a minute.
    Returns (builder, bond_pairs, height).
    """
    rng = np.random.default_rng(seed)
    w = np.sqrt(3.0) * r  # flat-to-flat width: the horizontal pitch
    cols = max(2, int(round(np.sqrt(2.0 * n))))  # about twice as wide as high
    rows = int(np.ceil(n / cols))
    k = np.arange(n)
    i, j = k % cols, k // cols
    cx = (i + 0.5 + 0.5 * (j % 2)) * w
    cy = r + 1.5 * r * j
    width, height = (cols + 0.5) * w, 1.5 * r * (rows - 1) + 2 * r
    # grains: each hexagon belongs to its nearest grain seed (a Voronoi partition of the lattice)
    n_grains = max(1, n // grain_size)
    seeds = np.stack([rng.uniform(0, width, n_grains), rng.uniform(0, height, n_grains)], 1)
    from scipy.spatial import cKDTree

    grain = cKDTree(seeds).query(np.stack([cx, cy], 1))[1]
    b = builder_cls()
    a = np.pi / 6 + np.pi / 3 * np.arange(6)  # pointy-top hexagons: flats face the row's neighbours
    ring = r * np.stack([np.cos(a), np.sin(a)], 1)
    centres = np.stack([cx, cy], 1)
    b.add_bodies(ring[None] + centres[:, None], density=density,
                 velocity=np.stack([np.zeros(n), -strain_rate * cy], 1), grain=grain)
    # lattice neighbours: east in the row, and the two above (offset by the row's parity)
    nb = [(k[i + 1 < cols], k[i + 1 < cols] + 1)]
    up = j + 1 < rows
    for di in (0, 1):
        # a row's hexagon touches, in the row above, the one at the same column and the one
        # left (even rows) or right (odd rows) of it
        shift = np.where(j % 2 == 0, di - 1, di)
        ii = i + shift
        ok = up & (ii >= 0) & (ii < cols)
        nb.append((k[ok], (j[ok] + 1) * cols + ii[ok]))
    pa = np.concatenate([p for p, _ in nb])
    pb = np.concatenate([q for _, q in nb])
    keep = (pb < n) & (grain[pa] == grain[np.minimum(pb, n - 1)])
    pairs = np.stack([pa[keep], pb[keep]], 1)
    b.add_bonds(pairs)
    t = 2 * r
    plate = lambda y0, y1: np.array([[-t, y0], [width + t, y0], [width + t, y1], [-t, y1]])  # noqa: E731
    b.add_wall(plate(-t, 0.0), name="bottom")
    b.add_wall(plate(height, height + t), motion="velocity", velocity=(0.0, -strain_rate * height),
               name="top")
    b.add_wall(np.array([[-t, 0], [0, 0], [0, height], [-t, height]]), name="left")
    b.add_wall(np.array([[width, 0], [width + t, 0], [width + t, height], [width, height]]), name="right")
    b.set_domain(-2 * t, -2 * t, width + 2 * t, height + 2 * t)
    return b, pairs, height
