"""Warp kernels of gouge-warp, one module per stage (installed as gouge_warp.kernels)."""
