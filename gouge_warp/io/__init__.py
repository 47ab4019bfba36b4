"""Output of a run (see docs/output.md).

- :mod:`.vtk`: ParaView snapshots (.vtp) and the run's .pvd collection; offscreen pictures.
- :mod:`.hdf5`: the run file (series, snapshots, breakage log, configuration; H5MD layout).
- :mod:`.checkpoint`: checkpoints, their validation and the restart of a run.
- :mod:`.atomic`: atomic file replacement, used by every writer here.
- :mod:`.progress`: progress bar and the run log.
- :mod:`.plots`: PNG plots of curves and bodies (matplotlib).

The submodules are imported on demand (pyvista is slow to import).
"""
