"""The samples of the reference scenes (SCENARIOS.md), one function each.

    brazilian_sample(...)  one disc split into subgrains, centred at the origin
    oedometer_sample(...)  n angular grains in the box [0, box_size]^2
    shear_sample(...)      n angular grains in a periodic layer between two toothed blocks
    make_sample(scene, seed, **params)

Every argument is a scene parameter (SI units), named as in SCENARIOS.md where it is listed
there; a bad value raises ValueError with the parameter's name and allowed range.

Randomness: one numpy SeedSequence(seed) spawns independent streams for the grain sizes, the
grain shapes, the packing and each grain's subgrains, so the same seed gives the same sample bit
for bit.
"""

from __future__ import annotations

import inspect
import math
import time

import numpy as np

from .fourier import FourierDescriptors, descriptor_stats, grain_outline, polygon_area, polygon_centroid
from .packing import BoxContainer, LayerContainer, lognormal_diameters, pack_grains
from .sample import Sample
from .subgrains import split_grain
from .teeth import ToothProfile, toothed_block

__all__ = ["SCENES", "brazilian_sample", "make_sample", "oedometer_sample", "scene_parameters", "shear_sample"]

SCENES = ("brazilian", "oedometer", "shear")

_DEFAULT_DESCRIPTORS = FourierDescriptors()

# Solid fractions the inflate-and-relax packing reaches with the default grains in the toothed
# layer (docs/geometry.md): above MAX_LAYER_FRACTION the layer starts at the thickness of
# START_LAYER_FRACTION instead of the requested one.
MAX_LAYER_FRACTION = 0.76
START_LAYER_FRACTION = 0.74


# --- validation -----------------------------------------------------------------------------
def _num(name: str, value, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> float:
    lb, rb = ("(" if lo_open else "["), (")" if hi_open else "]")
    allowed = f"{lb}{lo:g}, {hi:g}{rb}"
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in {allowed}, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number in {allowed}, got {value!r}")
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise ValueError(f"{name} must be in {allowed}, got {value!r}")
    return v


def _int(name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        if isinstance(value, float) and value.is_integer() and lo <= value <= hi:
            return int(value)
        raise ValueError(f"{name} must be an integer in [{lo}, {hi}], got {value!r}")
    return int(value)


def _descriptors(fourier_d2, fourier_d3, fourier_d8, fourier_beta, fourier_gamma, fourier_n_max):
    try:
        return FourierDescriptors(
            d2=fourier_d2, d3=fourier_d3, d8=fourier_d8, beta=fourier_beta, gamma=fourier_gamma,
            n_max=fourier_n_max,
        )
    except ValueError as err:
        msg = str(err)
        for key in ("d2", "d3", "d8", "beta", "gamma", "n_max"):
            if msg.startswith(key + " "):
                msg = "fourier_" + msg
                break
        raise ValueError(msg) from None


def _split_params(subgrain_size, lattice_noise, sliver_fraction, vertex_merge_fraction, gap_ini, outline_spacing):
    _num("lattice_noise", lattice_noise, 0.0, 1.0)
    _num("sliver_fraction", sliver_fraction, 0.0, 0.5)
    _num("vertex_merge_fraction", vertex_merge_fraction, 1e-6, 0.05)
    _num("gap_ini", gap_ini, 0.0, 0.01 * subgrain_size)
    if outline_spacing is None:
        outline_spacing = subgrain_size / 3.0
    _num("outline_spacing", outline_spacing, 0.05 * subgrain_size, 2.0 * subgrain_size)
    return float(outline_spacing)


def _check_teeth_fit_the_layer(profile: ToothProfile, layer_thickness: float) -> None:
    """The teeth of the two blocks must not reach past each other's tips.

    With the mean free thickness h, the tip-to-tip distance is h + 2 A / s - 2 H (A: tooth area,
    s: spacing, H: height), i.e. h - H (2 - (b + t) / s) for base and tip widths b and t; at zero
    or below the top teeth would shear straight through the bottom ones.
    """
    shape = 2.0 - (profile.tooth_base_width + profile.tooth_tip_width) / profile.tooth_spacing
    if shape <= 0.0 or profile.tooth_height * shape < layer_thickness:
        return
    limit = layer_thickness / shape
    raise ValueError(
        f"tooth_height must be in [0, {limit:g}) m for layer_thickness = {layer_thickness:g} m: teeth of "
        f"{profile.tooth_height:g} m overlap the other block's teeth across the layer (tip-to-tip distance "
        f"{layer_thickness - profile.tooth_height * shape:g} m); lower tooth_height or raise layer_thickness"
    )


# --- assembly -------------------------------------------------------------------------------
def _streams(seed: int, n_grains: int):
    ss = np.random.SeedSequence(seed)
    sizes, shapes, packing, sub = ss.spawn(4)
    return (
        np.random.default_rng(sizes),
        np.random.default_rng(shapes),
        np.random.default_rng(packing),
        [np.random.default_rng(s) for s in sub.spawn(n_grains)],
    )


def _is_convex(xy: np.ndarray) -> bool:
    d1 = np.concatenate([xy[1:], xy[:1]]) - xy
    d2 = np.concatenate([d1[1:], d1[:1]])
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    scale = np.hypot(*d1.T) * np.hypot(*d2.T)
    return bool((cross >= -1e-9 * scale).all())


def _assemble(
    bodies, positions, angles, sub_rngs, *, subgrain_size, split_kw, period=None, x0=0.0
) -> dict:
    """Split every grain (in its body frame), move the pieces to the world, collect bonds."""
    polygons, grain_id, bonds, lengths, outlines = [], [], [], [], []
    stats: dict = {}
    for g, (body, pos, ang, rng) in enumerate(zip(bodies, positions, angles, sub_rngs)):
        split = split_grain(body, subgrain_size, rng, **split_kw)
        c, s = math.cos(ang), math.sin(ang)
        rot_t = np.array([[c, s], [-s, c]])
        offset = len(polygons)
        for p in split.polygons:
            w = p @ rot_t + pos
            if period is not None:
                cx = polygon_centroid(w)[0]
                w[:, 0] -= period * math.floor((cx - x0) / period)
            polygons.append(w)
        outlines.append(body @ rot_t + pos)
        grain_id.append(np.full(len(split.polygons), g, dtype=np.int32))
        bonds.append(split.bonds.astype(np.int64) + offset)
        lengths.append(split.bond_length)
        for k, v in split.stats.items():
            stats[k] = stats.get(k, 0) + v
    n_vert = np.array([len(p) for p in polygons])
    return {
        "polygons": polygons,
        "grain_id": np.concatenate(grain_id).astype(np.int32),
        "bonds": np.concatenate(bonds).astype(np.int32).reshape(-1, 2),
        "bond_length": np.concatenate(lengths).astype(np.float64),
        "grain_outlines": outlines,
        "subgrain_stats": {
            **stats,
            "vertices_per_subgrain_mean": float(n_vert.mean()),
            "vertices_per_subgrain_max": int(n_vert.max()),
            "min_edge_length": float(min(np.hypot(*(np.concatenate([p[1:], p[:1]]) - p).T).min() for p in polygons)),
        },
        "n_nonconvex_subgrains": int(sum(not _is_convex(p) for p in polygons)),
    }


def _finish(parts: dict, *, preset, params, domain, walls, solid_fraction, timings, extra=None) -> Sample:
    info = {
        "preset": preset,
        "seed": params["seed"],
        "parameters": params,
        "timings": timings,
        "grain_descriptors": descriptor_stats(parts["grain_outlines"]),
        "subgrains": parts["subgrain_stats"],
        "n_nonconvex_subgrains": parts["n_nonconvex_subgrains"],
        "subgrain_size_definition": "equal-area diameter; lattice spacing = 0.952 subgrain_size",
    }
    info.update(extra or {})
    return Sample(
        polygons=parts["polygons"],
        grain_id=parts["grain_id"],
        bonds=parts["bonds"],
        bond_length=parts["bond_length"],
        grain_outlines=parts["grain_outlines"],
        domain=domain,
        walls=walls,
        solid_fraction=float(solid_fraction),
        info=info,
    )


# --- presets ----------------------------------------------------------------------------------
def brazilian_sample(
    disc_diameter: float = 200e-6,
    subgrain_size: float = 10e-6,
    lattice_noise: float = 0.3,
    seed: int = 0,
    *,
    sliver_fraction: float = 0.1,
    vertex_merge_fraction: float = 0.01,
    gap_ini: float = 0.0,
    outline_spacing: float | None = None,
) -> Sample:
    """One disc of diameter disc_diameter (m) centred at the origin, split into subgrains.

    subgrain_size: mean subgrain diameter d (m, equal-area); ~ (D/d)^2 subgrains.
    lattice_noise: seed displacement bound, fraction of d.
    sliver_fraction: pieces below this fraction of pi d^2/4 are merged into a neighbour.
    vertex_merge_fraction: vertices closer than this fraction of d are merged.
    gap_ini: initial-contact tolerance (m); boundaries closer than this are bonded.
    outline_spacing: vertex spacing along the disc outline (m), default d/3. The vertex count
        is even and the first vertex is at the top, so the poles (where the platens touch)
        are vertices. The polygon has the area of the disc of diameter disc_diameter.
    The domain is the disc's bounding box; solid_fraction is 1 (the disc is solid); no walls
    (the scene adds its platens).
    """
    t0 = time.perf_counter()
    seed = _int("seed", seed, 0, 2**63 - 1)
    d_disc = _num("disc_diameter", disc_diameter, 0.0, 1.0, lo_open=True)
    d = _num("subgrain_size", subgrain_size, d_disc / 400.0, d_disc)
    spacing = _split_params(d, lattice_noise, sliver_fraction, vertex_merge_fraction, gap_ini, outline_spacing)
    params = dict(disc_diameter=d_disc, subgrain_size=d, lattice_noise=float(lattice_noise), seed=seed,
                  sliver_fraction=float(sliver_fraction), vertex_merge_fraction=float(vertex_merge_fraction),
                  gap_ini=float(gap_ini), outline_spacing=spacing)
    _, shape_rng, _, sub_rngs = _streams(seed, 1)
    disc = grain_outline(FourierDescriptors.disc(), shape_rng, diameter=d_disc, spacing=spacing,
                         start_angle=0.5 * math.pi, even=True)
    t1 = time.perf_counter()
    parts = _assemble([disc], np.zeros((1, 2)), np.zeros(1), sub_rngs, subgrain_size=d,
                      split_kw=dict(lattice_noise=float(lattice_noise), sliver_fraction=float(sliver_fraction),
                                    vertex_merge_fraction=float(vertex_merge_fraction), gap_ini=float(gap_ini)))
    t2 = time.perf_counter()
    r = float(np.hypot(*disc.T).max())
    return _finish(parts, preset="brazilian", params=params,
                   domain=dict(x0=-r, x1=r, y0=-r, y1=r, periodic_x=False), walls={}, solid_fraction=1.0,
                   timings=dict(outlines=t1 - t0, packing=0.0, subgrains=t2 - t1, total=t2 - t0),
                   extra={"disc_vertex_radius": r})


def _grains(n, d50, size_spread, desc, spacing, size_rng, shape_rng):
    diameters = lognormal_diameters(n, d50, size_spread, size_rng)
    bodies = [grain_outline(desc, shape_rng, diameter=float(dg), spacing=spacing) for dg in diameters]
    return diameters, bodies


def oedometer_sample(
    n_grains: int = 10,
    box_size: float = 100e-6,
    grain_diameter: float = 25e-6,
    subgrain_size: float = 2e-6,
    seed: int = 0,
    *,
    box_height: float | None = None,
    size_spread: float = 0.1,
    lattice_noise: float = 0.3,
    sliver_fraction: float = 0.1,
    vertex_merge_fraction: float = 0.01,
    gap_ini: float = 4e-10,
    outline_spacing: float | None = None,
    packing_gap: float | None = None,
    fourier_d2: float = _DEFAULT_DESCRIPTORS.d2,
    fourier_d3: float = _DEFAULT_DESCRIPTORS.d3,
    fourier_d8: float = _DEFAULT_DESCRIPTORS.d8,
    fourier_beta: float = _DEFAULT_DESCRIPTORS.beta,
    fourier_gamma: float = _DEFAULT_DESCRIPTORS.gamma,
    fourier_n_max: int = _DEFAULT_DESCRIPTORS.n_max,
) -> Sample:
    """n_grains angular grains in the box [0, box_size] x [0, box_height] (m), rigid walls.

    box_height: height of the box (m), default box_size; a lower box gives a denser start
        (the packing reaches solid fractions up to ~0.75).
    grain_diameter: area-weighted median equivalent diameter of the grains (m).
    size_spread: standard deviation of ln(grain diameter).
    packing_gap: smallest clearance between grains and between grains and walls (m), default
        1e-3 grain_diameter; must exceed gap_ini so that no initial contact forms between
        grains.
    fourier_*: Fourier descriptors of the outlines (see FourierDescriptors).
    Other parameters as in brazilian_sample. No walls are returned: the box is the domain.
    """
    t0 = time.perf_counter()
    seed = _int("seed", seed, 0, 2**63 - 1)
    n = _int("n_grains", n_grains, 1, 100000)
    box = _num("box_size", box_size, 0.0, 1.0, lo_open=True)
    height = box if box_height is None else _num("box_height", box_height, 0.05 * box, 20.0 * box)
    dg = _num("grain_diameter", grain_diameter, 0.0, math.inf, lo_open=True)
    if dg > 0.5 * min(box, height):
        # the box cannot be smaller than the grains: name both sides of the comparison
        raise ValueError(
            f"grain_diameter must be in (0, {0.5 * min(box, height):g}] m (half the smaller side of the box: "
            f"box_size = {box:g} m, box_height = {height:g} m), got {grain_diameter!r}; enlarge box_size "
            "or lower grain_diameter"
        )
    d = _num("subgrain_size", subgrain_size, dg / 200.0, dg)
    spread = _num("size_spread", size_spread, 0.0, 1.0)
    spacing = _split_params(d, lattice_noise, sliver_fraction, vertex_merge_fraction, gap_ini, outline_spacing)
    gap = 1e-3 * dg if packing_gap is None else packing_gap
    gap = _num("packing_gap", gap, float(gap_ini), 0.05 * dg, lo_open=True)
    desc = _descriptors(fourier_d2, fourier_d3, fourier_d8, fourier_beta, fourier_gamma, fourier_n_max)
    params = dict(n_grains=n, box_size=box, grain_diameter=dg, subgrain_size=d, seed=seed, box_height=height,
                  size_spread=spread,
                  lattice_noise=float(lattice_noise), sliver_fraction=float(sliver_fraction),
                  vertex_merge_fraction=float(vertex_merge_fraction), gap_ini=float(gap_ini),
                  outline_spacing=spacing, packing_gap=gap,
                  **{f"fourier_{k}": v for k, v in desc.to_dict().items()})
    size_rng, shape_rng, pack_rng, sub_rngs = _streams(seed, n)
    _, bodies = _grains(n, dg, spread, desc, spacing, size_rng, shape_rng)
    t1 = time.perf_counter()
    container = BoxContainer(0.0, box, 0.0, height)
    grain_area = sum(polygon_area(b) for b in bodies)
    if grain_area > 0.75 * container.free_area:
        raise ValueError(
            f"n_grains = {n} grains of grain_diameter = {dg:g} m fill {grain_area / container.free_area:.2f} "
            f"of the box (box_size = {box:g} m, box_height = {height:g} m); the packing reaches at most "
            "~0.75: lower n_grains or grain_diameter, or enlarge box_size or box_height"
        )
    try:
        packing = pack_grains(bodies, container, pack_rng, gap=gap)
    except ValueError as err:
        raise ValueError(
            f"the {n} grains (n_grains) of grain_diameter = {dg:g} m do not fit the box_size = {box:g} m x "
            f"box_height = {height:g} m box at solid fraction {grain_area / container.free_area:.2f}: lower "
            f"n_grains or grain_diameter, or enlarge box_size or box_height ({err})"
        ) from None
    t2 = time.perf_counter()
    parts = _assemble(bodies, packing.positions, packing.angles, sub_rngs, subgrain_size=d,
                      split_kw=dict(lattice_noise=float(lattice_noise), sliver_fraction=float(sliver_fraction),
                                    vertex_merge_fraction=float(vertex_merge_fraction), gap_ini=float(gap_ini)))
    t3 = time.perf_counter()
    return _finish(parts, preset="oedometer", params=params,
                   domain=dict(x0=0.0, x1=box, y0=0.0, y1=height, periodic_x=False), walls={},
                   solid_fraction=packing.solid_fraction,
                   timings=dict(outlines=t1 - t0, packing=t2 - t1, subgrains=t3 - t2, total=t3 - t0),
                   extra={"packing": packing.info})


def shear_sample(
    n_grains: int = 70,
    d50: float = 285e-6,
    subgrain_size: float = 28.5e-6,
    layer_thickness: float = 3e-3,
    period_length: float = 2e-3,
    tooth_height: float = 1e-3,
    tooth_spacing: float = 2e-3,
    seed: int = 0,
    *,
    tooth_base_width: float = 1e-3,
    tooth_tip_width: float = 0.2e-3,
    block_thickness: float = 0.5e-3,
    size_spread: float = 0.15,
    lattice_noise: float = 0.3,
    sliver_fraction: float = 0.1,
    vertex_merge_fraction: float = 0.01,
    gap_ini: float = 6e-9,
    outline_spacing: float | None = None,
    packing_gap: float | None = None,
    fourier_d2: float = _DEFAULT_DESCRIPTORS.d2,
    fourier_d3: float = _DEFAULT_DESCRIPTORS.d3,
    fourier_d8: float = _DEFAULT_DESCRIPTORS.d8,
    fourier_beta: float = _DEFAULT_DESCRIPTORS.beta,
    fourier_gamma: float = _DEFAULT_DESCRIPTORS.gamma,
    fourier_n_max: int = _DEFAULT_DESCRIPTORS.n_max,
) -> Sample:
    """A gouge layer, periodic in x with period period_length, between two toothed blocks.

    layer_thickness: mean free thickness of the layer (m): the free area between the two blocks
        (teeth excluded) divided by period_length. The blocks' base lines (the flat faces the
        teeth stand on) are y = 0 and y = layer_thickness + 2 * tooth area / tooth_spacing;
        the domain is x in [0, period_length), y between the base lines. When the grains cannot
        be freed at that thickness the top block is raised in 1 % steps: info["layer"] gives
        the requested and the reached thickness.
    d50: area-weighted (sieve) median equivalent diameter of the grains (m).
    size_spread: standard deviation of ln(grain diameter).
    tooth_height, tooth_spacing, tooth_base_width, tooth_tip_width: trapezoidal teeth (m);
        bottom tooth centres at (k + 1/4) tooth_spacing, top ones at (k + 3/4) tooth_spacing.
        The teeth of the two blocks must not overlap across the layer: tooth_height <
        layer_thickness / (2 - (tooth_base_width + tooth_tip_width) / tooth_spacing).
    block_thickness: slab thickness of each block behind its base line (m).
    walls: "bottom_block" and "top_block", CCW polygons spanning exactly [0, period_length].
    Other parameters as in oedometer_sample (packing_gap default 2e-3 d50).
    """
    t0 = time.perf_counter()
    seed = _int("seed", seed, 0, 2**63 - 1)
    n = _int("n_grains", n_grains, 1, 100000)
    dg = _num("d50", d50, 0.0, 1.0, lo_open=True)
    d = _num("subgrain_size", subgrain_size, dg / 200.0, dg)
    h = _num("layer_thickness", layer_thickness, dg, 10.0, lo_open=True)
    spread = _num("size_spread", size_spread, 0.0, 1.0)
    grain_max = dg * math.exp(3.0 * spread) * 1.6  # generous bound of the largest grain extent
    length = _num("period_length", period_length, 0.0, 10.0, lo_open=True)
    if length < 2.0 * grain_max:
        raise ValueError(
            f"period_length must be in [{2.0 * grain_max:g}, 10] m (at least twice the largest grain "
            f"extent for the periodic minimum image), got {period_length!r}"
        )
    _num("tooth_height", tooth_height, 0.0, 10.0)
    _num("tooth_spacing", tooth_spacing, 0.0, 10.0, lo_open=True)
    _num("tooth_base_width", tooth_base_width, 0.0, float(tooth_spacing), lo_open=True)
    _num("tooth_tip_width", tooth_tip_width, 0.0, float(tooth_base_width))
    _num("block_thickness", block_thickness, 0.0, 10.0, lo_open=True)
    profile = ToothProfile(float(tooth_height), float(tooth_spacing), float(tooth_base_width), float(tooth_tip_width))
    profile.teeth_per_period(length)
    _check_teeth_fit_the_layer(profile, h)
    spacing = _split_params(d, lattice_noise, sliver_fraction, vertex_merge_fraction, gap_ini, outline_spacing)
    gap = 2e-3 * dg if packing_gap is None else packing_gap
    gap = _num("packing_gap", gap, float(gap_ini), 0.05 * dg, lo_open=True)
    desc = _descriptors(fourier_d2, fourier_d3, fourier_d8, fourier_beta, fourier_gamma, fourier_n_max)
    params = dict(n_grains=n, d50=dg, subgrain_size=d, layer_thickness=h, period_length=length,
                  tooth_height=float(tooth_height), tooth_spacing=float(tooth_spacing), seed=seed,
                  tooth_base_width=float(tooth_base_width), tooth_tip_width=float(tooth_tip_width),
                  block_thickness=float(block_thickness), size_spread=spread, lattice_noise=float(lattice_noise),
                  sliver_fraction=float(sliver_fraction), vertex_merge_fraction=float(vertex_merge_fraction),
                  gap_ini=float(gap_ini), outline_spacing=spacing, packing_gap=gap,
                  **{f"fourier_{k}": v for k, v in desc.to_dict().items()})
    size_rng, shape_rng, pack_rng, sub_rngs = _streams(seed, n)
    _, bodies = _grains(n, dg, spread, desc, spacing, size_rng, shape_rng)
    t1 = time.perf_counter()
    bottom_c, top_c = 0.25 * profile.tooth_spacing, 0.75 * profile.tooth_spacing
    container = LayerContainer(x0=0.0, period_length=length, y0=0.0, thickness=h, profile=profile,
                               block_thickness=float(block_thickness), bottom_tooth_centre=bottom_c,
                               top_tooth_centre=top_c)
    grain_area = sum(polygon_area(b) for b in bodies)
    if grain_area > MAX_LAYER_FRACTION * container.free_area:
        # out of reach of the packing: start from the thickness of a reachable solid fraction
        container.raise_top(grain_area / (START_LAYER_FRACTION * container.free_area) - 1.0)
    packing = pack_grains(bodies, container, pack_rng, gap=gap, max_iterations=20000)
    t2 = time.perf_counter()
    parts = _assemble(bodies, packing.positions, packing.angles, sub_rngs, subgrain_size=d,
                      split_kw=dict(lattice_noise=float(lattice_noise), sliver_fraction=float(sliver_fraction),
                                    vertex_merge_fraction=float(vertex_merge_fraction), gap_ini=float(gap_ini)),
                      period=length, x0=0.0)
    t3 = time.perf_counter()
    top_y = container.top_base_y
    block_kw = dict(x0=0.0, period_length=length, block_thickness=float(block_thickness))
    walls = {
        "bottom_block": toothed_block(profile, base_y=0.0, facing="up", tooth_centre=bottom_c, **block_kw),
        "top_block": toothed_block(profile, base_y=top_y, facing="down", tooth_centre=top_c, **block_kw),
    }
    layer = {
        "layer_thickness_definition": "mean free thickness = free area between the blocks / period_length",
        "requested_layer_thickness": h,
        "layer_thickness": container.thickness,
        "reached_requested_thickness": packing.reached_target,
        "base_to_base": top_y,
        "tip_to_tip": top_y - 2.0 * profile.tooth_height,
        "teeth_area_per_period": container.teeth_area,
        "bottom_tooth_centres": (bottom_c + profile.tooth_spacing * np.arange(length / profile.tooth_spacing)).tolist(),
        "top_tooth_centres": (top_c + profile.tooth_spacing * np.arange(length / profile.tooth_spacing)).tolist(),
        "tooth_profile": profile.to_dict(),
    }
    return _finish(parts, preset="shear", params=params,
                   domain=dict(x0=0.0, x1=length, y0=0.0, y1=top_y, periodic_x=True), walls=walls,
                   solid_fraction=packing.solid_fraction,
                   timings=dict(outlines=t1 - t0, packing=t2 - t1, subgrains=t3 - t2, total=t3 - t0),
                   extra={"packing": packing.info, "layer": layer})


_PRESETS = {"brazilian": brazilian_sample, "oedometer": oedometer_sample, "shear": shear_sample}


def scene_parameters(scene: str) -> dict:
    """The parameters of a scene's preset and their defaults."""
    if scene not in _PRESETS:
        raise ValueError(f"scene must be one of {', '.join(SCENES)}, got {scene!r}")
    sig = inspect.signature(_PRESETS[scene])
    return {k: p.default for k, p in sig.parameters.items()}


def make_sample(scene: str, seed: int = 0, **params) -> Sample:
    """The sample of a reference scene: "brazilian" | "oedometer" | "shear"."""
    allowed = scene_parameters(scene)
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)} for scene {scene!r}; allowed: {', '.join(sorted(allowed))}"
        )
    return _PRESETS[scene](seed=seed, **params)
