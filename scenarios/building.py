"""Helpers the scenes share to assemble a Model: a sample's bodies and bonds, a box, lists."""

from __future__ import annotations

import numpy as np


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """The axis-aligned rectangle [x0, x1] x [y0, y1] (m) as a CCW polygon (4 x 2)."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def add_sample_bodies(builder, sample, density: float) -> None:
    """Add every subgrain of a geometry Sample as a dynamic body (density in kg/m^3; the body
    index is the subgrain index, named "subgrain k") and declare its bonds."""
    for k, polygon in enumerate(sample.polygons):
        builder.add_body(polygon, density=density, grain=int(sample.grain_id[k]), name=f"subgrain {k}")
    builder.add_bonds(sample.bonds)


def number_list(text, name: str) -> list[float]:
    """The sorted numbers of a comma-separated parameter such as "0,0.5e-3,1.5e-3" (empty: none);
    ValueError naming the parameter otherwise."""
    try:
        return sorted(float(v) for v in str(text).split(",") if v.strip())
    except ValueError:
        raise ValueError(f"{name} must be comma-separated numbers, got {text!r}") from None
