"""Throughput peer: Debian's LAMMPS (body rounded/polygon) on a hexagon packing.

This module builds a scene comparable to gouge-warp's compression benchmark:
N unbonded regular hexagons of equal size on a triangular lattice (by default
gouge-warp's own throughput lattice: pitch 1.9 r, flats facing neighbours,
+-2 degree orientation noise; or, with layout="random", a jittered lattice of
randomly turned hexagons), periodic in x, compressed between a fixed flat bottom wall and a top platen (a rigid row of
hexagons) pushed down by a constant load, then runs LAMMPS on one core and
reports body-steps per second for the timed part of the run.

Only numpy and subprocess are used.  The LAMMPS input is the template
``in.polygon_compress`` next to this file; every parameter is passed with
``-var`` so the template itself is never edited.

Units are nondimensional (LAMMPS ``units lj``): length = the hexagon's
enclosing radius r (outer radius, rounding included), mass = areal density *
r^2, and time follows from the contact stiffness.  See README.md for why SI
values were not used and how the model differs from gouge-warp's.

Usage::

    python benchmarks/peers/lammps_polygon.py              # N=1000, 3000 steps
    python benchmarks/peers/lammps_polygon.py 4000 3000 --workdir /tmp/w \\
        --repeats 3 --layout aligned
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TEMPLATE = HERE / "in.polygon_compress"

# Names tried, in order, for the LAMMPS binary (Debian ships /usr/bin/lmp).
_BINARIES = ("lmp", "lmp_serial", "lmp_mpi", "lammps")

# ----------------------------------------------------------------- model
# Geometry (lengths in units of the enclosing radius r).
ROUND_RADIUS = 0.05           # rounding radius of the polygon's corners/edges
CORE_RADIUS = 1.0 - ROUND_RADIUS   # circumradius of the sharp core hexagon
ALIGNED_PITCH = 1.9           # lattice pitch of layout "aligned" (gouge-warp's)
RANDOM_PITCH = 2.04           # lattice pitch of layout "random"
# Material / contact.
AREAL_DENSITY = 1.0
K_N = 1.0e4                   # normal contact stiffness (force / length)
DAMPING_RATIO = 0.3           # normal damping as a fraction of critical
MU = 0.5
CUT_INNER = 0.05              # interaction range beyond contact (no cohesion)
DELTA_UA = 1.0
STEPS_PER_CONTACT_PERIOD = 70  # dt = T_contact / this
# Load: normal stress (force per length) on the top platen, chosen so that a
# contact carrying the force of one lattice column (PLATEN_PRESSURE * 2 r)
# overlaps 0.2 % of r.
PLATEN_PRESSURE = K_N * 0.002 / 2.0
SKIN = 0.4                    # neighbour skin (pair cutoff is 2 * 0.95)
# Compaction before the timed run (not timed).
PREP_CHUNK = 500              # steps per prep chunk
PREP_MAX_CHUNKS = 60
# Viscous drag during prep, per body: PREP_DRAG_COLUMN / (number of rows),
# so the drag of a whole column (~ rows/2 moving bodies) against the load is
# the same at every N and the platen comes down at ~1-2 r per unit time.
PREP_DRAG_COLUMN = 11.0
PREP_DT_FACTOR = 2.5          # prep time step = this * benchmark time step
# Compaction ends when the platen's mean speed over a chunk has been below
# PREP_STRAIN_RATE * height for two chunks in a row.
PREP_STRAIN_RATE = 1.0e-3
# Then a settle run with drag SETTLE_DRAG_COLUMN / rows per body: about
# critical damping of the slowest vibration of a column of `rows` contacts
# (frequency ~ (pi/2) sqrt(k_n/m) / rows), for ~5 of its periods / (2 pi).
SETTLE_DRAG_COLUMN = 510.0
SETTLE_STEPS_PER_ROW = 20


def hexagon_mass_inertia() -> tuple[float, float]:
    """Mass and polar moment of inertia of one hexagon of enclosing radius 1.

    The rounded outline is approximated by the sharp hexagon of
    circumradius 1 (its area is 1.5 % smaller than the rounded one's).
    """
    area = 1.5 * math.sqrt(3.0)            # regular hexagon, circumradius 1
    mass = AREAL_DENSITY * area
    izz = 5.0 / 12.0 * mass                # (5/12) m R^2, R = 1
    return mass, izz


def contact_parameters() -> dict:
    """Stiffness, damping and time step, with the numbers they come from."""
    mass, _ = hexagon_mass_inertia()
    m_eff = 0.5 * mass                     # two equal bodies
    omega = math.sqrt(K_N / m_eff)
    t_contact = 2.0 * math.pi / omega      # period of one undamped contact
    c_n = 2.0 * DAMPING_RATIO * math.sqrt(K_N * m_eff)
    dt = t_contact / STEPS_PER_CONTACT_PERIOD
    return {
        "k_n": K_N,
        "c_n": c_n,
        "c_t": 0.5 * c_n,
        "mu": MU,
        "delta_ua": DELTA_UA,
        "cut_inner": CUT_INNER,
        "dt": dt,
        "t_contact": t_contact,
        # Verlet stability limit for a single undamped contact: 2 / omega.
        "dt_critical_single_contact": 2.0 / omega,
    }


def outer_area() -> float:
    """Area of one rounded hexagon (core hexagon + rounding band)."""
    return (1.5 * math.sqrt(3.0) * CORE_RADIUS**2
            + 6.0 * CORE_RADIUS * ROUND_RADIUS + math.pi * ROUND_RADIUS**2)


# ----------------------------------------------------------------- packing
def _lattice_shape(n: int) -> tuple[int, int]:
    """Columns and rows of a lattice with >= n sites and width ~ 2 x height."""
    # width = nx * a, height = ny * a * sqrt(3)/2; ask for width = 2 height.
    ny = max(1, int(round(math.sqrt(n / (2.0 * math.sqrt(3.0) / 2.0)))))
    nx = int(math.ceil(n / ny))
    return nx, ny


def bulk_solid_fraction(x: np.ndarray, y: np.ndarray, lx: float, ylo: float,
                        yhi: float) -> float:
    """Solid fraction of the middle half of the layer between ylo and yhi.

    Each hexagon's area is spread evenly over the height of its enclosing
    circle [y - 1, y + 1]; the part falling in the band [ylo + h/4,
    yhi - h/4] (h = yhi - ylo) is summed and divided by the band's area.
    A bulk density that ignores the layers next to the walls and does not
    jump by whole rows as the band edges cross a lattice row.
    """
    h = yhi - ylo
    lo, hi = ylo + 0.25 * h, yhi - 0.25 * h
    part = np.clip(np.minimum(y + 1.0, hi) - np.maximum(y - 1.0, lo), 0.0, 2.0)
    return float(part.sum() / 2.0 * outer_area() / (lx * (hi - lo)))


def hexagon_packing(n_bodies: int, seed: int = 0,
                    layout: str = "aligned") -> dict:
    """Centres and orientations of n non-overlapping hexagons on a lattice.

    layout "aligned" (default) is gouge-warp's throughput scene
    (benchmarks/common.py, hexagon_packing): a triangular lattice of pitch
    ALIGNED_PITCH (1.9 r), round(sqrt(2 n)) columns, rows filled in order,
    every hexagon with its flats facing its neighbours and turned by a random
    +-2 degrees; solid fraction of the lattice cell 0.83.

    layout "random": a triangular lattice of pitch RANDOM_PITCH (2.04 r, so
    enclosing circles never meet), each centre moved by a random offset that
    keeps them apart and each hexagon turned by a random angle; surplus
    lattice sites are removed at random.

    Either way the top platen is one more lattice row above the packing.
    """
    rng = np.random.default_rng(seed)
    if layout == "aligned":
        a = ALIGNED_PITCH
        nx = max(2, int(round(math.sqrt(2.0 * n_bodies))))
        ny = int(math.ceil(n_bodies / nx))
    elif layout == "random":
        a = RANDOM_PITCH
        nx, ny = _lattice_shape(n_bodies)
    else:
        raise ValueError(f"layout must be 'aligned' or 'random', got {layout!r}")
    row = a * math.sqrt(3.0) / 2.0
    jj, ii = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    x = ((ii + 0.5 * (jj % 2)) * a).ravel().astype(float)
    y = (0.5 * a + jj * row).ravel().astype(float)
    if layout == "aligned":
        x, y = x[:n_bodies], y[:n_bodies]
        # vertices at 30 + 60 k degrees: flats face the six lattice neighbours
        theta = math.pi / 6.0 + np.radians(2.0) * rng.uniform(-1.0, 1.0,
                                                              n_bodies)
        platen_theta = math.pi / 6.0
        platen_reach = 1.0       # the platen's lowest point is a vertex tip
    else:
        keep = np.sort(rng.choice(x.size, size=n_bodies, replace=False))
        x, y = x[keep], y[keep]
        jmax = 0.49 * (a - 2.0)
        rad = jmax * np.sqrt(rng.random(n_bodies))
        ang = 2.0 * math.pi * rng.random(n_bodies)
        x += rad * np.cos(ang)
        y += rad * np.sin(ang)
        theta = (math.pi / 3.0) * rng.random(n_bodies)
        platen_theta = 0.0       # flat side down
        platen_reach = CORE_RADIUS * math.sqrt(3.0) / 2.0 + ROUND_RADIUS
    lx = nx * a
    x = np.mod(x, lx)
    ybot = 0.0
    py = 0.5 * a + ny * row
    px = (np.arange(nx) + 0.5 * (ny % 2)) * a
    return {
        "layout": layout, "pitch": a,
        "x": x, "y": y, "theta": theta, "lx": lx,
        "platen_x": px, "platen_y": py, "platen_theta": platen_theta,
        "platen_reach": platen_reach,
        "n_rows": ny, "n_cols": nx, "ybot": ybot, "ytop": py - platen_reach,
        "solid_fraction": n_bodies * outer_area() / (lx * (py - platen_reach
                                                           - ybot)),
        "bulk_solid_fraction": bulk_solid_fraction(x, y, lx, ybot,
                                                   py - platen_reach),
    }


def hexagon_vertices(theta: float) -> np.ndarray:
    """Core hexagon vertices (6, 2), counter-clockwise, relative to centre."""
    k = np.arange(6)
    phi = theta + k * math.pi / 3.0
    return CORE_RADIUS * np.stack([np.cos(phi), np.sin(phi)], axis=1)


def write_data(path: Path, pack: dict) -> None:
    """LAMMPS data file for atom_style body rounded/polygon.

    Type 1: the free hexagons; type 2: the top platen's hexagons.
    """
    n = pack["x"].size
    n_platen = pack["platen_x"].size
    mass, izz = hexagon_mass_inertia()
    # A flat plate: Ixx = Iyy = Izz / 2 (in-plane isotropic for a hexagon).
    inertia = (0.5 * izz, 0.5 * izz, izz, 0.0, 0.0, 0.0)
    xs = np.concatenate([pack["x"], pack["platen_x"]])
    ys = np.concatenate([pack["y"], np.full(n_platen, pack["platen_y"])])
    th = np.concatenate([pack["theta"],
                         np.full(n_platen, pack["platen_theta"])])
    types = [1] * n + [2] * n_platen
    ylo = pack["ybot"] - 2.0
    yhi = pack["platen_y"] + 2.0
    total = n + n_platen
    out = [
        "gouge-warp peer: rounded hexagons, enclosing radius 1 (lj units)",
        "",
        f"{total} atoms",
        f"{total} bodies",
        "2 atom types",
        "",
        f"0.0 {pack['lx']:.12g} xlo xhi",
        f"{ylo:.12g} {yhi:.12g} ylo yhi",
        "-0.5 0.5 zlo zhi",
        "",
        "Atoms # body",
        "",
    ]
    for i in range(total):
        # atom-ID atom-type bodyflag mass x y z
        out.append(f"{i + 1} {types[i]} 1 {mass:.12g} "
                   f"{xs[i]:.12g} {ys[i]:.12g} 0.0")
    out += ["", "Bodies", ""]
    ndouble = 6 + 3 * 6 + 1
    for i in range(total):
        out.append(f"{i + 1} 1 {ndouble}")
        out.append("6")
        out.append(" ".join(f"{v:.12g}" for v in inertia))
        for vx, vy in hexagon_vertices(th[i]):
            out.append(f"{vx:.12g} {vy:.12g} 0.0")
        out.append(f"{2.0 * ROUND_RADIUS:.12g}")   # rounding *diameter*
    path.write_text("\n".join(out) + "\n")


# ----------------------------------------------------------------- LAMMPS
def lammps_binary() -> str | None:
    for name in _BINARIES:
        found = shutil.which(name)
        if found:
            return found
    return None


def _has_styles(binary: str) -> bool:
    try:
        text = subprocess.run([binary, "-h"], capture_output=True, text=True,
                              timeout=60, env=_env()).stdout
    except (OSError, subprocess.SubprocessError):
        return False
    return all(s in text for s in ("body/rounded/polygon", "wall/body/polygon",
                                   "nve/body"))


def lammps_available() -> bool:
    """True when a LAMMPS binary with the rounded-polygon body styles exists."""
    binary = lammps_binary()
    return binary is not None and _has_styles(binary)


def _env() -> dict:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    return env


def _float(pattern: str, text: str) -> float | None:
    """The last match of pattern in text, as a float."""
    found = re.findall(pattern, text)
    return float(found[-1]) if found else None


def _line_at(log: str, prefix: str, start: int = 0) -> int:
    """Offset of the first line beginning with prefix (printed, not echoed)."""
    m = re.compile(rf"^{re.escape(prefix)}", re.M).search(log, start)
    return m.start() if m else -1


def _section(log: str, start: str, end: str) -> str:
    i = _line_at(log, start)
    if i < 0:
        return ""
    j = _line_at(log, end, i)
    return log[i:j if j >= 0 else len(log)]


def _thermo_rows(text: str) -> list[dict]:
    """Thermo rows (step ke pe press y_platen) found in text."""
    rows = []
    num = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
    pat = re.compile(rf"\s*(\d+)\s+({num})\s+({num})\s+({num})\s+({num})\s*")
    for line in text.splitlines():
        m = pat.fullmatch(line)
        if m:
            rows.append({"step": int(m.group(1)), "ke": float(m.group(2)),
                         "pe": float(m.group(3)), "press": float(m.group(4)),
                         "y_platen": float(m.group(5))})
    return rows


_LOOP = re.compile(r"Loop time of (\S+) on (\d+) procs for (\d+) steps "
                   r"with (\d+) atoms")


def parse_log(log: str) -> dict:
    """Numbers read back from a LAMMPS log of in.polygon_compress."""
    out: dict = {}
    m = re.search(r"LAMMPS \(([^)]*)\)", log)
    out["lammps_version"] = m.group(1) if m else None
    bench = _section(log, "BENCH start", "BENCH end")
    loops = _LOOP.findall(bench)
    out["loop_times"] = [float(t) for t, _, _, _ in loops]
    out["loop_steps"] = sorted({int(st) for _, _, st, _ in loops})
    out["loop_atoms"] = sorted({int(a) for _, _, _, a in loops})
    out["procs"] = sorted({int(p) for _, p, _, _ in loops})
    out["ave_neighs_per_atom"] = _float(r"Ave neighs/atom = (\S+)", bench)
    out["neighbor_list_builds"] = [int(x) for x in re.findall(
        r"Neighbor list builds = (\d+)", bench)]
    out["dangerous_builds"] = [int(x) for x in re.findall(
        r"Dangerous builds = (\d+)", bench)]
    out["pair_time_percent"] = [float(x) for x in re.findall(
        r"^Pair\s*\|.*\|\s*(\S+)\s*$", bench, re.M)]
    prep = re.findall(r"^PREP chunk (\d+) y_platen (\S+) drift (\S+) pe (\S+)",
                      log, re.M)
    out["prep_chunks"] = len(prep)
    prep_loops = _LOOP.findall(log[:max(0, _line_at(log, "BENCH start"))])
    out["prep_steps"] = sum(int(st) for _, _, st, _ in prep_loops)
    out["prep_time_s"] = sum(float(t) for t, _, _, _ in prep_loops)
    out["bench_thermo"] = _thermo_rows(bench)
    return out


def read_vertex_dump(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(types (B,), vertices (B, 6, 2)) from the final local dump, by body id."""
    lines = path.read_text().splitlines()
    start = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ENTRIES"))
    data = np.loadtxt(lines[start + 1:], ndmin=2)
    # columns: index, body id, body type, vertex x, vertex y (in LAMMPS order)
    order = np.argsort(data[:, 1], kind="stable")
    data = data[order]
    n = data.shape[0] // 6
    data = data[: 6 * n].reshape(n, 6, -1)
    return data[:, 0, 2].astype(int), data[:, :, 3:5].copy()


def _point_segment_distance(p, a, b):
    """Distance from points p (..., 2) to segments a-b (..., 2)."""
    ab = b - a
    t = np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1),
                                                   1e-300)
    t = np.clip(t, 0.0, 1.0)
    d = p - (a + t[..., None] * ab)
    return np.sqrt(np.sum(d * d, axis=-1))


def count_contacts(types: np.ndarray, verts: np.ndarray, lx: float,
                   ybot: float) -> dict:
    """Contacts of the final state, per free hexagon (type 1).

    Two rounded hexagons touch when the distance between their sharp cores
    is below twice the rounding radius, which is when the pair style pushes
    them apart.  Platen hexagons (type 2) count as the top wall.
    """
    v = verts.copy()
    c = v.mean(axis=1)                                 # hexagon centres
    c[:, 0] = np.mod(c[:, 0], lx)
    v = v - verts.mean(axis=1)[:, None, :]             # vertices about centre
    n = len(c)
    reach = 2.0 * (CORE_RADIUS + ROUND_RADIUS)
    pi_list, pj_list, d_list = [], [], []
    chunk = 1024
    for s in range(0, n, chunk):
        d = c[None, :, :] - c[s:s + chunk, None, :]    # c_j - c_i
        d[..., 0] -= lx * np.round(d[..., 0] / lx)
        r2 = np.sum(d * d, axis=-1)
        ii, jj = np.nonzero(r2 < reach * reach)
        m = jj > ii + s
        pi_list.append(ii[m] + s)
        pj_list.append(jj[m])
        d_list.append(d[ii[m], jj[m], :])
    pi = np.concatenate(pi_list)
    pj = np.concatenate(pj_list)
    dij = np.concatenate(d_list)
    vi = v[pi]                                         # (P, 6, 2) about c_i
    vj = v[pj] + dij[:, None, :]                       # body j about c_i
    d1 = _point_segment_distance(vi[:, :, None, :], vj[:, None, :, :],
                                 np.roll(vj, -1, axis=1)[:, None, :, :])
    d2 = _point_segment_distance(vj[:, :, None, :], vi[:, None, :, :],
                                 np.roll(vi, -1, axis=1)[:, None, :, :])
    dmin = np.minimum(d1.min(axis=(1, 2)), d2.min(axis=(1, 2)))
    touch = dmin < 2.0 * ROUND_RADIUS
    # vertex-on-edge contact points, both ways (the pair style's contact
    # list; the analogue of gouge-warp's two-pass node-to-segment slots)
    points = ((d1.min(axis=2) < 2.0 * ROUND_RADIUS).sum(axis=1)
              + (d2.min(axis=2) < 2.0 * ROUND_RADIUS).sum(axis=1))
    ti, tj = types[pi[touch]], types[pj[touch]]
    free_free = int(np.sum((ti == 1) & (tj == 1)))
    free_platen = int(np.sum((ti == 1) ^ (tj == 1)))
    free = types == 1
    n_free = int(free.sum())
    per_body = np.zeros(n, dtype=int)
    np.add.at(per_body, pi[touch], 1)
    np.add.at(per_body, pj[touch], 1)
    ff = touch & (types[pi] == 1) & (types[pj] == 1)
    overlap = 2.0 * ROUND_RADIUS - dmin[ff]
    ymin = (verts[..., 1]).min(axis=1)
    bottom = int(np.sum(free & (ymin - ybot < ROUND_RADIUS)))
    platen_bottom = float(ymin[~free].min()) if (~free).any() else None
    ff_points = int(points[ff].sum())
    fp = touch & ((types[pi] == 1) ^ (types[pj] == 1))
    return {
        "vertex_contacts_per_body": (2.0 * ff_points + int(points[fp].sum()))
        / n_free,
        "bulk_solid_fraction": (bulk_solid_fraction(
            c[free, 0], c[free, 1], lx, ybot, platen_bottom)
            if platen_bottom is not None else None),
        "contacts_per_body": (2.0 * free_free + free_platen + bottom) / n_free,
        "body_contacts_per_body": 2.0 * free_free / n_free,
        "rattler_fraction": float(np.mean(per_body[free] == 0)),
        "mean_overlap": float(overlap.mean()) if overlap.size else 0.0,
        "max_overlap": float(overlap.max()) if overlap.size else 0.0,
        "bottom_wall_contacts": bottom,
        "platen_contacts": free_platen,
        "platen_y_min": platen_bottom,
    }


def run_lammps(n_bodies: int, steps: int, seed: int = 0,
               workdir: str | None = None, *, repeats: int = 3,
               layout: str = "aligned") -> dict:
    """Build the scene, run LAMMPS on one core, return throughput numbers.

    The benchmark is ``repeats`` back-to-back LAMMPS runs of ``steps`` steps
    each on the compacted packing; ``lammps_wall_time_s`` is the median of
    their "Loop time"s (all are in ``lammps_loop_times_s``).  The compaction
    before them (``prep_*``) is not timed.  body-steps/s counts the n_bodies
    free hexagons only, not the platen row.  ``layout`` picks the initial
    lattice (see hexagon_packing).
    """
    binary = lammps_binary()
    if binary is None:
        raise RuntimeError("no LAMMPS binary on PATH (apt-get install lammps)")
    wd = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="lmp_poly_"))
    wd.mkdir(parents=True, exist_ok=True)

    pack = hexagon_packing(n_bodies, seed, layout)
    n_platen = int(pack["platen_x"].size)
    data = wd / "data.hexagons"
    write_data(data, pack)
    inp = wd / TEMPLATE.name
    shutil.copyfile(TEMPLATE, inp)
    log = wd / "log.lammps"
    vertex_dump = wd / "vertices.final"
    if vertex_dump.exists():
        vertex_dump.unlink()

    cp = contact_parameters()
    variables = {
        "data": data.name,
        "steps": steps,
        "dt": cp["dt"],
        "k_n": cp["k_n"],
        "k_na": 0.0,
        "c_n": cp["c_n"],
        "c_t": cp["c_t"],
        "mu": cp["mu"],
        "delta_ua": cp["delta_ua"],
        "cut_inner": cp["cut_inner"],
        "skin": SKIN,
        "ybot": pack["ybot"],
        "load": PLATEN_PRESSURE * pack["pitch"],     # per platen hexagon
        "prep_chunk": PREP_CHUNK,
        "prep_max": PREP_MAX_CHUNKS,
        "prep_drag": PREP_DRAG_COLUMN / pack["n_rows"],
        "prep_dt": PREP_DT_FACTOR * cp["dt"],
        "v_settle": PREP_STRAIN_RATE * (pack["ytop"] - pack["ybot"]),
        "settle_drag": SETTLE_DRAG_COLUMN / pack["n_rows"],
        "settle_steps": max(PREP_CHUNK, SETTLE_STEPS_PER_ROW * pack["n_rows"]),
        "bench_repeats": repeats,
        "thermo_every": max(1, steps // 10),
        "vertex_dump": vertex_dump.name,
    }
    cmd = [binary, "-nocite", "-screen", "none", "-log", log.name,
           "-in", inp.name]
    for k, v in variables.items():
        cmd += ["-var", k, f"{v:.10g}" if isinstance(v, float) else str(v)]
    proc = subprocess.run(cmd, cwd=wd, env=_env(), capture_output=True,
                          text=True)
    text = log.read_text() if log.exists() else ""
    if proc.returncode != 0 or _line_at(text, "BENCH end") < 0:
        tail = "\n".join((text or proc.stdout + proc.stderr).splitlines()[-30:])
        raise RuntimeError(f"LAMMPS failed (rc={proc.returncode}):\n{tail}")
    info = parse_log(text)
    if (len(info["loop_times"]) != repeats or info["loop_steps"] != [steps]
            or info["loop_atoms"] != [n_bodies + n_platen]
            or info["procs"] != [1]):
        raise RuntimeError(f"unexpected benchmark runs in log: {info}")
    loop_time = float(np.median(info["loop_times"]))
    rows = info["bench_thermo"]

    contacts = {}
    if vertex_dump.exists():
        contacts = count_contacts(*read_vertex_dump(vertex_dump), pack["lx"],
                                  pack["ybot"])
    y_final = contacts.get("platen_y_min")
    result = {
        "lammps_body_steps_per_s": n_bodies * steps / loop_time,
        "lammps_wall_time_s": loop_time,
        "lammps_loop_times_s": info["loop_times"],
        "lammps_body_steps_per_s_all": [n_bodies * steps / t
                                        for t in info["loop_times"]],
        "lammps_version": info["lammps_version"],
        "n_bodies": n_bodies,
        "steps": steps,
        "input": str(inp),
        "data": str(data),
        "log": str(log),
        "command": " ".join(cmd),
        "pair_neighbors_per_body": info["ave_neighs_per_atom"],
        "n_platen_bodies": n_platen,
        "lammps_atom_steps_per_s": (n_bodies + n_platen) * steps / loop_time,
        "procs": info["procs"][0],
        "omp_num_threads": 1,
        "neighbor_list_builds": info["neighbor_list_builds"],
        "dangerous_builds": info["dangerous_builds"],
        "pair_time_percent": info["pair_time_percent"],
        "repeats": repeats,
        "dt": cp["dt"],
        "dt_critical_single_contact": cp["dt_critical_single_contact"],
        "platen_pressure": PLATEN_PRESSURE,
        "layout": layout,
        "initial_solid_fraction": pack["solid_fraction"],
        "initial_bulk_solid_fraction": pack["bulk_solid_fraction"],
        "final_solid_fraction": (
            n_bodies * outer_area() / (pack["lx"] * (y_final - pack["ybot"]))
            if y_final else None),
        "prep_chunks": info["prep_chunks"],
        "prep_steps": info["prep_steps"],
        "prep_time_s": info["prep_time_s"],
        "bench_pe_min": min((r["pe"] for r in rows), default=None),
        "bench_pe_max": max((r["pe"] for r in rows), default=None),
        "bench_press_min": min((r["press"] for r in rows), default=None),
        "bench_platen_travel": (rows[0]["y_platen"] - rows[-1]["y_platen"]
                                if rows else None),
    }
    result.update({f"final_{k}": v for k, v in contacts.items()
                   if k != "platen_y_min"})
    return result


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="LAMMPS rounded-hexagon "
                                 "throughput peer (one core)")
    ap.add_argument("n", nargs="?", type=int, default=1000)
    ap.add_argument("steps", nargs="?", type=int, default=3000)
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--layout", choices=["aligned", "random"],
                    default="aligned")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if not lammps_available():
        print(json.dumps({"lammps_available": False}))
        return 1
    result = run_lammps(a.n, a.steps, seed=a.seed, workdir=a.workdir,
                        repeats=a.repeats, layout=a.layout)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
