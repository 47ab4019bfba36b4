"""Throughput peer: Debian's LAMMPS (body rounded/polygon) on a hexagon packing.

This module builds a scene comparable to gouge-warp's compression benchmark:
N unbonded regular hexagons of equal size in a dense random packing (a
jittered triangular lattice with random orientations), periodic in x, held
between a fixed bottom wall and a top wall that moves down, then runs LAMMPS
on one core and reports body-steps per second for the timed part of the run.

Only numpy and subprocess are used.  The LAMMPS input is the template
``in.polygon_compress`` next to this file; every parameter is passed with
``-var`` so the template itself is never edited.

Units are nondimensional (LAMMPS ``units lj``): length = the hexagon's
enclosing radius r (outer radius, rounding included), mass = areal density *
r^2, and time follows from the contact stiffness.  See README.md for why SI
values were not used and how the model differs from gouge-warp's.

Usage::

    python benchmarks/peers/lammps_polygon.py            # N=1000, 3000 steps
    python benchmarks/peers/lammps_polygon.py 4000 2000  # N, steps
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
LATTICE_SPACING = 2.04        # centre spacing of the triangular lattice
# Material / contact.
AREAL_DENSITY = 1.0
K_N = 1.0e4                   # normal contact stiffness (force / length)
DAMPING_RATIO = 0.3           # normal damping as a fraction of critical
MU = 0.5
CUT_INNER = 0.05              # interaction range beyond contact (no cohesion)
DELTA_UA = 1.0
STEPS_PER_CONTACT_PERIOD = 70  # dt = T_contact / this


def hexagon_mass_inertia() -> tuple[float, float]:
    """Mass and polar moment of inertia of one hexagon of enclosing radius 1.

    The rounded outline is approximated by the sharp hexagon of
    circumradius 1 (the difference is below 1 %).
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


# ----------------------------------------------------------------- packing
def _lattice_shape(n: int) -> tuple[int, int]:
    """Columns and rows of a lattice with >= n sites and width ~ 2 x height."""
    # width = nx * a, height = ny * a * sqrt(3)/2; ask for width = 2 height.
    ny = max(1, int(round(math.sqrt(n / (2.0 * math.sqrt(3.0) / 2.0)))))
    nx = int(math.ceil(n / ny))
    return nx, ny


def hexagon_packing(n_bodies: int, seed: int = 0) -> dict:
    """Centres and orientations of n non-overlapping hexagons.

    A triangular lattice of spacing LATTICE_SPACING (> 2 r), each centre moved
    by a random offset that keeps enclosing circles apart, each hexagon turned
    by a random angle.  Surplus lattice sites are removed at random.
    """
    rng = np.random.default_rng(seed)
    a = LATTICE_SPACING
    nx, ny = _lattice_shape(n_bodies)
    row = a * math.sqrt(3.0) / 2.0
    jj, ii = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    x = (ii + 0.5 * (jj % 2)) * a
    y = 0.5 * a + jj * row
    x = x.ravel().astype(float)
    y = y.ravel().astype(float)
    keep = np.sort(rng.choice(x.size, size=n_bodies, replace=False))
    x, y = x[keep], y[keep]
    # Jitter inside a disc of radius (a - 2)/2 so enclosing circles never meet.
    jmax = 0.49 * (a - 2.0)
    rad = jmax * np.sqrt(rng.random(n_bodies))
    ang = 2.0 * math.pi * rng.random(n_bodies)
    x += rad * np.cos(ang)
    y += rad * np.sin(ang)
    theta = (math.pi / 3.0) * rng.random(n_bodies)
    lx = nx * a
    x = np.mod(x, lx)
    ybot = 0.0
    ytop = 0.5 * a + (ny - 1) * row + 0.5 * a
    outer_area = (1.5 * math.sqrt(3.0) * CORE_RADIUS**2
                  + 6.0 * CORE_RADIUS * ROUND_RADIUS
                  + math.pi * ROUND_RADIUS**2)
    return {
        "x": x, "y": y, "theta": theta, "lx": lx,
        "ybot": ybot, "ytop": ytop,
        "solid_fraction": n_bodies * outer_area / (lx * (ytop - ybot)),
    }


def hexagon_vertices(theta: float) -> np.ndarray:
    """Core hexagon vertices (6, 2), counter-clockwise, relative to centre."""
    k = np.arange(6)
    phi = theta + k * math.pi / 3.0
    return CORE_RADIUS * np.stack([np.cos(phi), np.sin(phi)], axis=1)


def write_data(path: Path, pack: dict) -> None:
    """LAMMPS data file for atom_style body rounded/polygon."""
    n = pack["x"].size
    mass, izz = hexagon_mass_inertia()
    # A flat plate: Ixx = Iyy = Izz / 2 (in-plane isotropic for a hexagon).
    inertia = (0.5 * izz, 0.5 * izz, izz, 0.0, 0.0, 0.0)
    ylo = pack["ybot"] - 2.0
    yhi = pack["ytop"] + 2.0
    out = [
        "gouge-warp peer: rounded hexagons, enclosing radius 1 (lj units)",
        "",
        f"{n} atoms",
        f"{n} bodies",
        "1 atom types",
        "",
        f"0.0 {pack['lx']:.12g} xlo xhi",
        f"{ylo:.12g} {yhi:.12g} ylo yhi",
        "-0.5 0.5 zlo zhi",
        "",
        "Atoms # body",
        "",
    ]
    for i in range(n):
        # atom-ID atom-type bodyflag mass x y z
        out.append(f"{i + 1} 1 1 {mass:.12g} "
                   f"{pack['x'][i]:.12g} {pack['y'][i]:.12g} 0.0")
    out += ["", "Bodies", ""]
    ndouble = 6 + 3 * 6 + 1
    for i in range(n):
        out.append(f"{i + 1} 1 {ndouble}")
        out.append("6")
        out.append(" ".join(f"{v:.12g}" for v in inertia))
        for vx, vy in hexagon_vertices(pack["theta"][i]):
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


def _float(pattern: str, text: str, last: bool = True) -> float | None:
    found = re.findall(pattern, text)
    if not found:
        return None
    return float(found[-1] if last else found[0])


def _thermo_rows(log: str, start_marker: str) -> list[dict]:
    """Thermo rows (step ke pe press) printed after start_marker."""
    text = log[log.find(start_marker):] if start_marker in log else ""
    rows = []
    num = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
    for line in text.splitlines():
        m = re.fullmatch(rf"\s*(\d+)\s+({num})\s+({num})\s+({num})\s*", line)
        if m:
            rows.append({"step": int(m.group(1)), "ke": float(m.group(2)),
                         "pe": float(m.group(3)), "press": float(m.group(4))})
        elif rows and line.startswith("Loop time"):
            break
    return rows


def parse_log(log: str) -> dict:
    """Numbers read back from a LAMMPS log of in.polygon_compress."""
    out: dict = {}
    m = re.search(r"LAMMPS \(([^)]*)\)", log)
    out["lammps_version"] = m.group(1) if m else None
    loops = re.findall(r"Loop time of (\S+) on (\d+) procs for (\d+) steps "
                       r"with (\d+) atoms", log)
    if loops:
        t, procs, steps, atoms = loops[-1]
        out.update(loop_time=float(t), procs=int(procs), loop_steps=int(steps),
                   loop_atoms=int(atoms))
    bench = log[log.find("BENCH start"):] if "BENCH start" in log else ""
    out["ave_neighs_per_atom"] = _float(r"Ave neighs/atom = (\S+)", bench)
    out["neighbor_list_builds"] = _float(r"Neighbor list builds = (\d+)", bench)
    out["dangerous_builds"] = _float(r"Dangerous builds = (\d+)", bench)
    m = re.search(r"Pair\s*\|[^|]*\|[^|]*\|[^|]*\|\s*\S+\s*\|\s*(\S+)", bench)
    out["pair_time_percent"] = float(m.group(1)) if m else None
    out["prep_strokes"] = len(re.findall(r"^PREP stroke", log, re.M))
    out["ytop_after_prep"] = _float(r"PREP done ytop (\S+)", log)
    rows = _thermo_rows(log, "BENCH start")
    out["bench_thermo"] = rows
    if rows:
        out["bench_pe_min"] = min(r["pe"] for r in rows)
        out["bench_press_min"] = min(r["press"] for r in rows)
    return out


def read_vertex_dump(path: Path) -> dict[int, np.ndarray]:
    """Body id -> (6, 2) vertex positions from the final write_dump local."""
    lines = path.read_text().splitlines()
    start = next(i for i, l in enumerate(lines) if l.startswith("ITEM: ENTRIES"))
    data = np.loadtxt(lines[start + 1:], ndmin=2)
    ids = data[:, 1].astype(int)
    xy = data[:, 2:4]
    order = np.argsort(ids, kind="stable")
    ids, xy = ids[order], xy[order]
    uniq, first = np.unique(ids, return_index=True)
    return {int(b): xy[f:f + 6] for b, f in zip(uniq, first)}


def _point_segment_distance(p, a, b):
    """Distance from points p (..., 2) to segments a-b (..., 2)."""
    ab = b - a
    t = np.sum((p - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1),
                                                   1e-300)
    t = np.clip(t, 0.0, 1.0)
    d = p - (a + t[..., None] * ab)
    return np.sqrt(np.sum(d * d, axis=-1))


def count_contacts(verts: dict[int, np.ndarray], lx: float, ybot: float,
                   ytop: float) -> dict:
    """Body-body and body-wall contacts of the final state.

    Two rounded hexagons touch when the distance between their sharp cores
    is below twice the rounding radius (the same test as the pair style's).
    """
    ids = sorted(verts)
    v = np.stack([verts[i] for i in ids])             # (N, 6, 2)
    v[..., 0] = np.mod(v[..., 0], lx)
    c = v.mean(axis=1)                                 # hexagon centres
    v = v - c[:, None, :]                              # vertices about centre
    n = len(ids)
    reach = 2.0 * (CORE_RADIUS + ROUND_RADIUS)
    pi_list, pj_list, shift_list = [], [], []
    chunk = 2048
    for s in range(0, n, chunk):
        d = c[s:s + chunk, None, :] - c[None, :, :]
        d[..., 0] -= lx * np.round(d[..., 0] / lx)
        r2 = np.sum(d * d, axis=-1)
        ii, jj = np.nonzero(r2 < reach * reach)
        ii = ii + s
        m = jj > ii
        pi_list.append(ii[m])
        pj_list.append(jj[m])
        shift_list.append(-d[ii[m] - s, jj[m], :])     # c_j - c_i, min image
    pi = np.concatenate(pi_list)
    pj = np.concatenate(pj_list)
    dij = np.concatenate(shift_list)
    vi = v[pi]                                         # (P, 6, 2) about c_i
    vj = v[pj] + dij[:, None, :]                       # body j about c_i
    ei_a, ei_b = vi, np.roll(vi, -1, axis=1)
    ej_a, ej_b = vj, np.roll(vj, -1, axis=1)
    d1 = _point_segment_distance(vi[:, :, None, :], ej_a[:, None], ej_b[:, None])
    d2 = _point_segment_distance(vj[:, :, None, :], ei_a[:, None], ei_b[:, None])
    dmin = np.minimum(d1.min(axis=(1, 2)), d2.min(axis=(1, 2)))
    touching = dmin < 2.0 * ROUND_RADIUS
    overlap = 2.0 * ROUND_RADIUS - dmin[touching]
    y = v[..., 1] + c[:, None, 1]
    wall_lo = int(np.sum(y.min(axis=1) - ybot < ROUND_RADIUS))
    wall_hi = int(np.sum(ytop - y.max(axis=1) < ROUND_RADIUS))
    n_pairs = int(touching.sum())
    area_frac_outer = None
    return {
        "contact_pairs": n_pairs,
        "contacts_per_body": 2.0 * n_pairs / n,
        "rattlers_fraction": float(np.mean(
            np.bincount(np.concatenate([pi[touching], pj[touching]]),
                        minlength=n) == 0)),
        "mean_overlap": float(overlap.mean()) if n_pairs else 0.0,
        "max_overlap": float(overlap.max()) if n_pairs else 0.0,
        "wall_contacts_bottom": wall_lo,
        "wall_contacts_top": wall_hi,
        "final_solid_fraction": area_frac_outer,
    }


def _outer_area() -> float:
    return (1.5 * math.sqrt(3.0) * CORE_RADIUS**2
            + 6.0 * CORE_RADIUS * ROUND_RADIUS + math.pi * ROUND_RADIUS**2)


def run_lammps(n_bodies: int, steps: int, seed: int = 0,
               workdir: str | None = None) -> dict:
    """Build the scene, run LAMMPS on one core, return throughput numbers.

    Only the final ``run`` (``steps`` steps) is timed; the compaction before
    it is reported separately (``prep_*``) and not included.
    """
    binary = lammps_binary()
    if binary is None:
        raise RuntimeError("no LAMMPS binary on PATH (apt-get install lammps)")
    wd = Path(workdir) if workdir else Path(tempfile.mkdtemp(prefix="lmp_poly_"))
    wd.mkdir(parents=True, exist_ok=True)

    pack = hexagon_packing(n_bodies, seed)
    data = wd / "data.hexagons"
    write_data(data, pack)
    inp = wd / TEMPLATE.name
    shutil.copyfile(TEMPLATE, inp)
    log = wd / "log.lammps"

    cp = contact_parameters()
    height = pack["ytop"] - pack["ybot"]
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
        "skin": 0.4,
        "ybot": pack["ybot"],
        "ytop": pack["ytop"],
        "prep_chunk": 250,
        # Each prep stroke shortens the gap by 1 % of its initial height.
        "prep_stroke": 0.01 * height,
        "prep_max": 40,
        "prep_drag": 5.0,
        # Stop compacting once the mean stored elastic energy per body is
        # about that of 2 contacts at 0.2 % of r overlap.
        "pe_target": 2 * 0.5 * cp["k_n"] * 0.002**2,
        # During the timed run the top wall moves a further 0.1 % of height.
        "bench_stroke": 0.001 * height,
        "thermo_every": max(1, steps // 10),
        "vertex_dump": "vertices.final",
    }
    cmd = [binary, "-nocite", "-screen", "none", "-log", log.name,
           "-in", inp.name]
    for k, v in variables.items():
        cmd += ["-var", k, f"{v:.10g}" if isinstance(v, float) else str(v)]
    proc = subprocess.run(cmd, cwd=wd, env=_env(), capture_output=True,
                          text=True)
    text = log.read_text() if log.exists() else ""
    if proc.returncode != 0 or "Loop time" not in text:
        tail = "\n".join((text or proc.stdout + proc.stderr).splitlines()[-30:])
        raise RuntimeError(f"LAMMPS failed (rc={proc.returncode}):\n{tail}")
    info = parse_log(text)
    if info.get("loop_steps") != steps or info.get("loop_atoms") != n_bodies:
        raise RuntimeError(f"unexpected final run in log: {info}")
    loop_time = info["loop_time"]

    contacts: dict = {}
    vd = wd / variables["vertex_dump"]
    if vd.exists():
        ytop_final = (info["ytop_after_prep"] or pack["ytop"]) \
            - variables["bench_stroke"]
        contacts = count_contacts(read_vertex_dump(vd), pack["lx"],
                                  pack["ybot"], ytop_final)
        contacts["final_solid_fraction"] = (
            n_bodies * _outer_area() / (pack["lx"] * (ytop_final - pack["ybot"])))

    return {
        "lammps_body_steps_per_s": n_bodies * steps / loop_time,
        "lammps_wall_time_s": loop_time,
        "lammps_version": info["lammps_version"],
        "n_bodies": n_bodies,
        "steps": steps,
        "input": str(inp),
        "data": str(data),
        "log": str(log),
        "command": " ".join(cmd),
        "pair_neighbors_per_body": info["ave_neighs_per_atom"],
        "neighbor_list_builds": info["neighbor_list_builds"],
        "dangerous_builds": info["dangerous_builds"],
        "pair_time_percent": info["pair_time_percent"],
        "procs": info["procs"],
        "omp_num_threads": 1,
        "initial_solid_fraction": pack["solid_fraction"],
        "prep_strokes": info["prep_strokes"],
        "bench_pe_min": info.get("bench_pe_min"),
        "bench_press_min": info.get("bench_press_min"),
        "bench_thermo": info["bench_thermo"],
        "dt": cp["dt"],
        "dt_critical_single_contact": cp["dt_critical_single_contact"],
        **{f"final_{k}" if not k.startswith("final_") else k: v
           for k, v in contacts.items()},
    }


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1000
    s = int(sys.argv[2]) if len(sys.argv) > 2 else 3000
    if not lammps_available():
        print(json.dumps({"lammps_available": False}))
        sys.exit(1)
    result = run_lammps(n, s, seed=0,
                        workdir=sys.argv[3] if len(sys.argv) > 3 else None)
    print(json.dumps(result, indent=2))
