"""Declared device arrays: one table per class says every array's name, dtype, length, unit
and meaning, and whether a checkpoint holds it.

Model, State, Contacts and Control list their arrays as :class:`Field` rows. Allocation,
checkpoints, HDF5 output and fingerprints walk these tables instead of keeping their own hand
lists, so a new array is declared once and every writer and reader sees it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

# element types by name, resolved against a precision's Types at allocation
DTYPES = ("scalar", "vec2", "vec3", "int32")


@dataclass(frozen=True)
class Field:
    """One declared device array.

    name: the attribute (and the checkpoint dataset) name.
    dtype: "scalar" (the model's precision), "vec2", "vec3" or "int32".
    length: the name of the model's count it is as long as ("n_bodies", "n_nodes", "n_slots",
        "n_bond_rows", "n_cells", "n_cell_items", "n_node_items", "status_size", "one", "n_worlds").
    unit: SI unit of the values (per component), "1" for counts, ids and flags.
    doc: what it holds.
    init: how a fresh object fills it: a number (every element), or "model:<name>" (a clone of
        the Model's device array of that name, e.g. the initial poses).
    checkpoint: a checkpoint stores it (everything a step reads and does not rewrite first).
    missing_ok: a checkpoint written before the field existed may lack it; it then loads as
        ``init`` (a constant), and the docstring of the field says what that means.
    """

    name: str
    dtype: str
    length: str
    unit: str
    doc: str
    init: float | str = 0
    checkpoint: bool = True
    missing_ok: bool = False

    def __post_init__(self):
        if self.dtype not in DTYPES:
            raise ValueError(f"field {self.name}: dtype must be one of {DTYPES}, got {self.dtype!r}")


def warp_dtype(types, dtype: str):
    return wp.int32 if dtype == "int32" else getattr(types, dtype)


def allocate(obj, fields: tuple[Field, ...], model) -> None:
    """Create every field of ``obj`` on the model's device (clones of the model's initial
    arrays, or constant fills): no kernel runs."""
    for f in fields:
        dtype = warp_dtype(model.types, f.dtype)
        if isinstance(f.init, str):
            source = getattr(model, f.init.removeprefix("model:"))
            arr = wp.clone(source)
        else:
            n = model.count(f.length)
            arr = wp.zeros(n, dtype=dtype, device=model.device) if f.init == 0 else wp.full(
                n, dtype(f.init) if f.dtype in ("scalar", "int32") else f.init, dtype=dtype, device=model.device)
        setattr(obj, f.name, arr)


def host_arrays(obj, fields: tuple[Field, ...]) -> dict[str, np.ndarray]:
    """Host copies of the checkpointed fields (``.numpy()`` of a CPU array is a live view: copied)."""
    return {f.name: getattr(obj, f.name).numpy().copy() for f in fields if f.checkpoint}


def load_host_arrays(obj, fields: tuple[Field, ...], arrays, what: str = "checkpoint") -> None:
    """Overwrite the checkpointed fields in place from host arrays, checking names and shapes
    (in place: a Simulator that recorded launches on these arrays keeps working)."""
    for f in fields:
        if not f.checkpoint:
            continue
        dst = getattr(obj, f.name)
        if f.name not in arrays:
            if f.missing_ok and not isinstance(f.init, str):
                dst.fill_(f.init)
                continue
            raise ValueError(f"{what} is missing state field {f.name!r}")
        src = np.asarray(arrays[f.name])
        if tuple(src.shape) != tuple(dst.numpy().shape):
            raise ValueError(f"{what} field {f.name!r} has shape {src.shape}, the model needs {dst.shape}")
        dst.assign(wp.array(src, dtype=dst.dtype, device=dst.device))


def field_table(fields: tuple[Field, ...]) -> str:
    """The fields as a Markdown table (docs/architecture.md is drawn from these)."""
    rows = ["| field | dtype | length | unit | checkpoint | meaning |", "|---|---|---|---|---|---|"]
    rows += [f"| `{f.name}` | {f.dtype} | {f.length} | {f.unit} | {'yes' if f.checkpoint else 'no'} | {f.doc} |"
             for f in fields]
    return "\n".join(rows)
