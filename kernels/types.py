"""Scalar and vector types of one precision mode, and small device helpers.

(Kernel modules do not use ``from __future__ import annotations``: Warp evaluates the
annotations of closure kernels and needs them as real types.)

Every kernel module builds its kernels from a factory keyed by the precision mode
("float64" or "float32"), so the benchmark can measure what float64 state costs and buys.
Kernels are created with ``module="unique"``: a scene compiles only the variants it uses.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import warp as wp

PRECISIONS = ("float64", "float32")

# Every kernel's decorator options. module="unique": each precision/variant build is its own
# module, compiled on first use. enable_backward=False: nothing differentiates through the
# simulator, and the adjoint code tripled the compile time of the law and the narrowphase.
KERNEL_OPTIONS = dict(module="unique", enable_backward=False)


class Status(enum.IntFlag):
    """Bits of the device-side status word (``status[StatusEntry.FLAGS]``); the host turns
    them into exceptions (Simulator.check)."""

    SLOT_OVERFLOW = 1  # a node touched more partner bodies than it has contact slots
    CELL_OVERFLOW = 2  # a broadphase grid cell received more segments than its capacity
    NONFINITE = 4  # a body pose or velocity became NaN/inf
    RUNAWAY = 8  # a body moved more than the runaway limit in one step
    EVENT_OVERFLOW = 16  # more bond-breakage events than the log can hold
    DEEP_PENETRATION = 32  # a contact gap below -overlap_limit (tunnelling risk)


class StatusEntry(enum.IntEnum):
    """Entries of the status array (int32, STATUS_SIZE long)."""

    FLAGS = 0  # the Status bits
    NEEDED_SLOTS = 1  # max contact slots a node needed
    NEEDED_CELL = 2  # max segments a grid cell needed
    BAD_BODY = 3  # a body that went non-finite, ran away or overlapped too deep
    BAD_STEP = 4  # the step at which it happened
    REBUILDS = 5  # number of grid rebuilds so far


STATUS_SIZE = 8


class BreakMode(enum.IntEnum):
    """Why a bond broke, as stored in the breakage event log."""

    TENSION = 1
    SHEAR = 2
    LOST = 3  # the bonded contact disappeared from the narrowphase (moved off its partner)


class WallMode(enum.IntFlag):
    """Which translational degrees of freedom of a wall are force-driven (a stress servo)."""

    VELOCITY = 0  # both imposed
    FORCE_X = 1
    FORCE_Y = 2


@dataclass(frozen=True)
class Types:
    """The Warp types of one precision mode."""

    precision: str
    scalar: type
    vec2: type
    vec3: type


@functools.cache
def types_for(precision: str) -> Types:
    if precision == "float64":
        return Types("float64", wp.float64, wp.vec2d, wp.vec3d)
    if precision == "float32":
        return Types("float32", wp.float32, wp.vec2f, wp.vec3f)
    raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")


@wp.func
def wrap_cell(i: int, n: int):
    """Index i wrapped into [0, n) (periodic grid columns)."""
    r = i % n
    if r < 0:
        r = r + n
    return r


@wp.func
def clamp_cell(i: int, n: int):
    return wp.min(wp.max(i, 0), n - 1)
