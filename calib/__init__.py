"""Calibration: features, the feed-forward network, Levenberg-Marquardt and the
baselines (Gauss-Newton, gradient descent, Adam, linear, fir, none), metrics.

Entry points: :func:`accelcal.calib.api.calibrate` -> :class:`accelcal.calib.report.CalibrationReport`,
:class:`accelcal.calib.model.CalibrationModel` (save / load / predict). The trainers are listed
once, in :data:`accelcal.calib.registry.TRAINERS` (each an :class:`accelcal.calib.trainer.Trainer`);
their algorithms work on :class:`accelcal.calib.lsq.Problem` directly:
:func:`accelcal.calib.lm.train_lm`, :func:`accelcal.calib.gauss_newton.train_gn`,
:func:`accelcal.calib.first_order.train_gd`, :func:`accelcal.calib.first_order.train_adam`.
The paper's Table 1 is reproduced by :func:`accelcal.evaluate.paper.reproduce`.
"""
