"""One conversion of Python and numpy values to what ``json`` writes as standard JSON.

Scenes, run folders and io/ all write numpy scalars, arrays and floats that may be NaN or
infinite; JSON has no NaN, so a non-finite number becomes ``null`` (Python's json would write
the non-standard ``NaN`` that other readers refuse).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def to_jsonable(value):
    """``value`` with numpy scalars turned into int / float / bool, arrays and tuples into lists,
    mapping keys into strings and non-finite floats into None, recursively; anything else as is."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def json_text(data, indent: int | None = 2) -> str:
    """``data`` as JSON text (see to_jsonable); what it cannot convert is written with str()."""
    return json.dumps(to_jsonable(data), indent=indent, default=str)


def numpy_default(o):
    """A ``json.dumps(default=...)`` hook for the files whose JSON must read back as written
    (checkpoint extras, run.h5 attributes): numpy scalars and arrays become numbers and lists,
    non-finite floats stay as ``json`` writes them (NaN restores as NaN); anything else raises
    TypeError."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")

