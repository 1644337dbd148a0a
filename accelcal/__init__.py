"""accelcal: simulation-backed validation of MEMS accelerometer calibration.

Data flow: ``scenarios/`` (highway-env TOML) -> reference path -> ``models/`` (MuJoCo
vehicle) -> truth -> ``sim/sensor/`` (MEMS accelerometer, wheel encoder) -> drive file ->
``calib/`` (features, network, Levenberg-Marquardt) -> metrics against the truth.

Layers, each importing only those below it (``tests/test_layers.py`` enforces it; ``python -m
accelcal.core.layers`` prints the rooms and arrows as measured, numbered as here):

0. :mod:`accelcal.core` -- errors and exit codes, atomic writes, progress, the drive file
   format, the cache, shared vocabularies, shipped presets;
1. :mod:`accelcal.sim` (the repository's ``sim/``, with ``models/`` and ``scenarios/`` as
   data) and :mod:`accelcal.calib` (``calib/``) side by side; the calibrator never imports
   the simulator, so it works on a user's recording;
2. :mod:`accelcal.evaluate` (oracle floors, the paper's Table 1, the demo, stress sweeps) and
   :mod:`accelcal.viewer` (the Rerun view: it receives data, it never simulates or trains) side
   by side; :mod:`accelcal.real` (real drives: stream import and alignment, the fused pose's
   reference, the simulator's twin of a real drive, band comparison) beside the viewer;
3. :mod:`accelcal.cli` and :mod:`accelcal.commands` -- the command line, a thin layer.
"""
from accelcal.core.version import __version__

__all__ = ["__version__"]
