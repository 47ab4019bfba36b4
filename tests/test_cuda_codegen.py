"""Every kernel variant compiles to CUDA code (PTX for sm_90, Hopper) through NVRTC, even on a
machine without a GPU: Warp's code generation and NVRTC run on the host. Catches a kernel that
builds for the CPU but not for CUDA (a construct the CUDA path rejects) before a scarce GPU
lease finds it. It is not a run: launches, graphs and results on a GPU are tested by the
``device`` tests where a GPU is present."""

import itertools
from pathlib import Path

import pytest
import warp as wp

from gouge_warp.kernels import broadphase, contact_law, integrate, narrowphase


def _variants():
    kernels = []
    # (batched: the variant of a batch of worlds, whose kernels skip a world that waits)
    for precision, periodic, batched in itertools.product(("float64", "float32"), (False, True), (False, True)):
        kernels += list(broadphase.build(precision, periodic, batched))
        kernels += [narrowphase.build(precision, periodic, batched, 4, bonded, lists)
                    for bonded, lists in itertools.product((False, True), (False, True))]
        if not batched:  # (the node lists' kernel has no batched variant: it reads no step counter)
            kernels += [broadphase.build_lists(precision, periodic, 4, bonded) for bonded in (False, True)]
        kernels += list(integrate.build(precision, periodic, batched))
    for precision, bonded, batched in itertools.product(("float64", "float32"), (False, True), (False, True)):
        kernels.append(contact_law.build(precision, bonded, batched))
    # the prototype wedge across convex corners (ContactOptions.corner_wedge), and the law
    # without its atomics that stage_times.py --law-bound times
    for precision, bonded in itertools.product(("float64", "float32"), (False, True)):
        kernels.append(contact_law.build(precision, bonded, False, 4, True, True))
    kernels.append(contact_law.build("float64", True, False, 4, False))
    return kernels


def test_every_kernel_compiles_for_cuda(tmp_path):
    kernels = _variants()
    try:
        first = wp.compile_aot_module(kernels[0].module, arch=90, use_ptx=True, module_dir=str(tmp_path))
    except Exception as exc:  # noqa: BLE001 - only a missing compiler skips; a codegen error fails
        if any(word in str(exc).lower() for word in ("nvrtc", "cuda toolkit", "cuda is not", "without cuda")):
            pytest.skip(f"NVRTC is not usable here: {exc}")
        raise
    artifacts = list(first)
    for kernel in kernels[1:]:
        artifacts += wp.compile_aot_module(kernel.module, arch=90, use_ptx=True, module_dir=str(tmp_path))
    # variants whose code is the same (a kernel that ignores periodicity) share one module
    assert len(artifacts) == len(kernels)
    assert all(path.exists() and path.suffix == ".ptx" and path.stat().st_size > 0 for path in map(Path, artifacts))
