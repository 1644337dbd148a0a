"""Names shared by every layer, defined once: sensor axes, truth modes, calibration references.

A command's ``choices=``, a spec validator and the drive schema all read these, so adding a
truth mode or a reference is one edit here plus the code that implements it.
"""
from __future__ import annotations

#: Sensor axes, nominal sensor frame: x forward, y left, z up (drive file columns ``*_x/y/z``).
AXES = ("x", "y", "z")

#: How the truth is made (``accelcal.sim.vehicle.truth``): ``kinematic`` replays the reference path as
#: prescribed motion through MuJoCo (``mj_inverse``); ``dynamic`` simulates the car tracking it.
TRUTH_MODES = ("kinematic", "dynamic")

#: What a calibrator is trained against (``accelcal.calib.protocol``): the true specific force
#: (``truth``), the true kinematic acceleration (``kinematic``), the wheel-encoder-derived
#: longitudinal acceleration (``encoder``, the paper's practical reference), or a real drive's fused
#: pose's specific force (``pose``: the ``f_ref_*`` columns, a reference good in its band, never truth).
REFERENCES = ("truth", "kinematic", "encoder", "pose")

#: Which truth a calibration is trained on and scored against (``accelcal.calib.protocol``):
#: ``band`` the truth through the sensor's own linear chain (``f_band``/``a_band``, what a
#: perfect unit outputs), ``instant`` the instantaneous truth (``f_true``/``a_kin``).
TIMINGS = ("band", "instant")
