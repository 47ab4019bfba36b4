"""Exceptions of gouge-warp. Each names what went wrong and what to change."""


class GougeWarpError(RuntimeError):
    """Base class of the simulator's run-time errors."""


class BufferOverflowError(GougeWarpError):
    """A fixed-capacity device buffer overflowed; the message names it and the size needed."""


class InstabilityError(GougeWarpError):
    """The integration blew up (non-finite or runaway body)."""


class GeometryError(ValueError):
    """A body, wall or sample is geometrically invalid (message names the body)."""
