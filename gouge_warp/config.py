"""Scene configuration: typed, validated parameters with SI units and allowed ranges.

Each scene declares its parameters once as a list of :class:`Param` (name, default, unit, range,
one-line meaning). Configurations come from defaults, a preset, a TOML/JSON file and
``--set name=value`` options, in that order; every value is checked and a bad one raises
ValueError naming the parameter and its allowed range. Unknown names (typos) are rejected with
the closest valid names. Parameter names follow SCENARIOS.md ("Parameter names").
"""

from __future__ import annotations

import difflib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any
import importlib.util

# pyvista is a dependency of the package, but a bare GPU machine may lack it: there the VTK
# snapshots default to off (HDF5 snapshots are written either way) instead of failing every run.
_HAVE_PYVISTA = importlib.util.find_spec("pyvista") is not None

INF = math.inf


@dataclass(frozen=True)
class Param:
    name: str
    default: Any
    unit: str = "-"
    low: float | None = None  # allowed range; None means unbounded on that side
    high: float | None = None
    doc: str = ""
    kind: type = float
    choices: tuple | None = None
    low_open: bool = True  # low bound excluded (e.g. stiffness > 0)
    nullable: bool = False

    def check(self, value: Any) -> Any:
        if value is None:
            if self.nullable:
                return None
            raise ValueError(f"{self.name} must be given ({self.describe()})")
        if self.choices is not None:
            if value not in self.choices:
                raise ValueError(f"{self.name} must be one of {list(self.choices)}, got {value!r}")
            return value
        if self.kind is bool:
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("true", "1", "yes", "on"):
                    return True
                if low in ("false", "0", "no", "off"):
                    return False
            if isinstance(value, bool):
                return value
            raise ValueError(f"{self.name} must be true or false, got {value!r}")
        if self.kind is str:
            return str(value)
        try:
            if self.kind is int:
                if isinstance(value, float) and not value.is_integer():
                    raise ValueError
                v = int(value)
            else:
                v = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{self.name} must be {'an integer' if self.kind is int else 'a number'} "
                             f"({self.describe()}), got {value!r}") from None
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"{self.name} must be finite ({self.describe()}), got {value!r}")
        lo_bad = self.low is not None and (v <= self.low if self.low_open else v < self.low)
        hi_bad = self.high is not None and v > self.high
        if lo_bad or hi_bad:
            raise ValueError(f"{self.name} = {value!r} is out of range: allowed {self.range_text()}")
        return v

    def range_text(self) -> str:
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        left = "(" if (self.low is None or self.low_open) else "["
        right = ")" if self.high is None else "]"
        unit = "" if self.unit == "-" else f" {self.unit}"
        return f"{left}{lo}, {hi}{right}{unit}"

    def describe(self) -> str:
        return f"{self.doc}, {self.range_text()}" if self.doc else self.range_text()


def common_params() -> list[Param]:
    """Parameters every scene shares (the contact law, numerics and run options)."""
    return [
        Param("k_n", 5.6e15, "Pa/m", 0, None, "normal contact stiffness"),
        Param("k_t", 5.6e15, "Pa/m", 0, None, "tangential contact stiffness"),
        Param("k_bond", 5.6e15, "Pa/m", 0, None, "bond normal stiffness in tension"),
        Param("t_bond", 300e6, "Pa", 0, None, "bond tensile strength", low_open=False),
        Param("c_bond", 300e6, "Pa", 0, None, "bond cohesion", low_open=False),
        Param("mu_p", 0.5, "-", 0, 10, "contact friction coefficient", low_open=False),
        Param("gamma", 0.3, "-", 0, 0.99, "normalised contact damping ratio", low_open=False),
        Param("gap_ini", 4e-10, "m", 0, None, "initial gap below which subgrains are bonded", low_open=False),
        Param("density", 2700.0, "kg/m^3", 0, None, "grain density"),
        Param("seed", 0, "-", 0, 2**31 - 1, "random seed of the sample", kind=int, low_open=False),
        Param("sample_file", "", kind=str, doc="a sample.npz to build the run from instead of generating the "
              "sample from the seed (one from `gouge-warp sample`, or a run folder's own): the same bodies to the "
              "last bit on every machine; its geometry parameters must be this run's (empty: generate)"),
        Param("dt_safety", 0.7, "-", 0, 1.0, "time step as a fraction of the critical estimate"),
        Param("device", "auto", kind=str, doc="cpu | cuda | cuda:N | auto"),
        Param("precision", "float64", kind=str, choices=("float64", "float32"), doc="state precision"),
        Param("node_spacing", None, "m", 0, None, "extra contour nodes on subgrain edges (None: vertices only)",
              nullable=True),
        Param("skin", None, "m", 0, None, "broadphase skin (None: 0.1 x the median segment length)", nullable=True),
        Param("overlap_fraction", None, "-", 0, 0.5, "overlap guard: a contact overlap deeper than this fraction of "
              "the median subgrain size stops the run (None: the scene's own, 0.2; 0.4 for the Brazilian disc)",
              nullable=True),
        Param("lattice_noise", 0.3, "-", 0, 0.5, "seed noise of the subgrain lattice, fraction of subgrain_size",
              low_open=False),
        Param("check_interval", 200, "steps", 1, None, "steps between status checks", kind=int, low_open=False),
        Param("checkpoint_every_s", 600.0, "s", 0, None, "wall time between checkpoints"),
        Param("snapshot_every", 100, "records", 0, None, "records between VTK/HDF5 snapshots (0: none)",
              kind=int, low_open=False),
        Param("vtk", _HAVE_PYVISTA, kind=bool, doc="write VTK snapshots for ParaView (needs pyvista; default true "
              "where it is installed); HDF5 snapshots are written either way"),
        Param("max_wall_time_s", None, "s", 0, None, "stop cleanly after this wall time, with a checkpoint that "
              "`gouge-warp resume` continues (None: no limit)", nullable=True),
        Param("max_steps", None, "steps", 0, None, "stop cleanly, as max_wall_time_s does, at the first record "
              "after this many steps (None: no limit); a trial run of a fixed, reproducible length",
              kind=int, nullable=True),
    ]


class Config(dict):
    """A resolved configuration: a dict of validated values plus the scene's parameter table."""

    def __init__(self, params: list[Param], values: dict):
        super().__init__(values)
        self.params = {p.name: p for p in params}

    def law_dict(self) -> dict:
        return {k: self[k] for k in ("k_n", "k_t", "mu_p", "gamma", "k_bond", "t_bond", "c_bond", "gap_ini")}

    def table(self) -> list[dict]:
        return [dict(name=p.name, value=self[p.name], unit=p.unit, meaning=p.doc) for p in self.params.values()]


def resolve(params: list[Param], *layers: dict | None) -> Config:
    """Defaults, then each layer in turn (a preset, a file, --set values); all checked."""
    table = {p.name: p for p in params}
    values = {p.name: p.default for p in params}
    for layer in layers:
        for key, value in (layer or {}).items():
            if key not in table:
                close = difflib.get_close_matches(key, table, n=3)
                hint = f"; did you mean {', '.join(close)}?" if close else ""
                if key == "seeds" and "seed" in table:
                    # (the cohort issue wrote it as --set seeds=0..19; it is an option of `run`)
                    hint = "; a cohort of sample seeds is `gouge-warp run SCENE --seeds 0..19`, one seed is seed=N"
                raise ValueError(f"unknown parameter {key!r}{hint} (valid: {', '.join(sorted(table))})")
            values[key] = value
    checked = {name: table[name].check(v) for name, v in values.items()}
    return Config(params, checked)


def parse_set(items: list[str] | None) -> dict:
    """``["k_n=1e15", "seed=3"]`` -> {"k_n": "1e15", "seed": "3"} (checked later by type)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set expects name=value, got {item!r}")
        k, v = item.split("=", 1)
        k, v = k.strip(), v.strip()
        out[k] = None if v.lower() in ("none", "null") else v
    return out


def read_config_file(path: str | Path) -> dict:
    """A TOML or JSON file of parameter values (a ``[parameters]`` table, or top-level keys)."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"config file {str(p)!r} does not exist")
    text = p.read_text()
    try:
        data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
    except ValueError as e:  # json.JSONDecodeError and tomllib.TOMLDecodeError: name the file
        kind = "JSON" if p.suffix == ".json" else "TOML"
        raise ValueError(f"config file {str(p)!r} is not valid {kind}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config file {str(p)!r} must hold a table of name = value pairs, "
                         f"got a {type(data).__name__}")
    if "parameters" in data and isinstance(data["parameters"], dict):
        data = data["parameters"]
    return data
