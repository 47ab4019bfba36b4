"""Scenes of gouge-warp (installed as gouge_warp.scenarios)."""
