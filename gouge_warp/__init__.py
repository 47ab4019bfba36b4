"""gouge-warp: a 2D discrete-element simulator of breakable angular grains on NVIDIA Warp."""

__version__ = "0.1.0"
