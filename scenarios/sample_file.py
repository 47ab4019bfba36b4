"""A run built from a saved sample instead of one generated from its seed.

Why: a sample is regenerated on the machine that runs it, and the packing's inflate-and-relax
iterations turn another machine's last bits (numpy, scipy, GEOS, the CPU's libm) into
nanometres. The H200's oedometer reference placed its subgrains up to 5.3 nm from where this
machine puts them, and a fresh run on each started from different grains
(docs/shear_and_oedometer.md). ``--set sample_file=PATH`` builds the run from the polygons,
grains and bonds of a ``sample.npz``: one that `gouge-warp sample` wrote, or the one every run
writes into its folder. Two machines then start from the same geometry to the last bit.

The file must have been made for this scene with this run's geometry parameters (seed, sizes,
noise, ...). A mismatch is refused, naming each differing parameter, so that a run's config.json
never describes a sample it did not use.
"""

from __future__ import annotations

import hashlib
import io
import math
from pathlib import Path

import numpy as np

from gouge_warp.geometry.sample import Sample, load_sample_npz, save_sample_npz


def sample_digest(sample: Sample) -> str:
    """SHA-256 of a sample's geometry and topology (polygons, grain of each subgrain, bonds), to
    the last bit: equal digests, the same starting bodies. (The .npz file's own bytes hold a
    zip timestamp, so they are not hashed.)"""
    h = hashlib.sha256()
    for p in sample.polygons:
        h.update(np.ascontiguousarray(p, dtype=np.float64).tobytes())
        h.update(b"|")
    h.update(np.ascontiguousarray(sample.grain_id, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(sample.bonds, dtype=np.int64).tobytes())
    return h.hexdigest()


def sample_bytes(sample: Sample) -> bytes:
    """The sample as the bytes of a sample.npz (for an atomic write into a run folder)."""
    buf = io.BytesIO()
    save_sample_npz(sample, buf)
    return buf.getvalue()


def _same(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool) or not all(isinstance(v, (int, float)) for v in (a, b)):
        return a == b
    return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=0.0)


def load_sample_for(scene, path: str | Path) -> Sample:
    """The sample in ``path`` for ``scene`` (its name and configuration): ValueError naming
    sample_file if the file is missing or not a sample, was made for another scene, or with
    geometry parameters other than the scene's."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise ValueError(f"sample_file {str(path)!r} does not exist (a sample.npz: `gouge-warp sample SCENE "
                         f"--out DIR` writes one, and every run writes its own into its folder)")
    try:
        sample = load_sample_npz(p)
    except Exception as exc:  # (a zip that is not ours, a truncated file, another format)
        raise ValueError(f"sample_file {str(path)!r} is not a sample.npz: {exc}") from None
    made_for = sample.info.get("preset")
    if made_for != scene.name:
        raise ValueError(f"sample_file {str(path)!r} holds a {made_for} sample; this run is {scene.name}")
    config = scene.config
    differ = [f"{k} = {v!r} in the file, {config[k]!r} here"
              for k, v in sorted(sample.info.get("parameters", {}).items())
              if k in config and not _same(v, config[k])]
    if differ:
        raise ValueError(f"sample_file {str(path)!r} was made with other geometry parameters than this run's: "
                         + "; ".join(differ) + " (set them to the file's, or leave sample_file out)")
    return sample
