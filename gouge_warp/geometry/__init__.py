"""Sample geometry: Fourier grains, Voronoi subgrains and bonds, packings, toothed blocks.

Plain Python (numpy, scipy, shapely), run once before a simulation. The entry points:

    make_sample(scene, seed, **params) -> Sample        scene: brazilian | oedometer | shear
    brazilian_sample(...), oedometer_sample(...), shear_sample(...)
    sample_summary(sample), save_sample_png(sample, path), check_sample(sample)

docs/geometry.md describes the method, the defaults and the measured counts.
"""

from .fourier import FourierDescriptors, descriptor_stats, grain_outline, shape_descriptors
from .presets import SCENES, brazilian_sample, make_sample, oedometer_sample, scene_parameters, shear_sample
from .sample import Sample, load_sample_npz, sample_summary, save_sample_npz, save_sample_png
from .subgrains import split_grain
from .validate import check_packing, check_sample

__all__ = [
    "SCENES",
    "FourierDescriptors",
    "Sample",
    "brazilian_sample",
    "check_packing",
    "check_sample",
    "descriptor_stats",
    "grain_outline",
    "load_sample_npz",
    "make_sample",
    "oedometer_sample",
    "sample_summary",
    "save_sample_npz",
    "save_sample_png",
    "scene_parameters",
    "shape_descriptors",
    "shear_sample",
    "split_grain",
]
