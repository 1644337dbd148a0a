"""The stages of :func:`accelcal.calib.api.calibrate`, one module each, in the order a call runs them:

1. :mod:`~accelcal.calib.stages.options` -- the keyword arguments, typed and checked once
   (:class:`~accelcal.calib.stages.options.CalibrateOptions`);
2. :mod:`~accelcal.calib.stages.prepare` -- the drives checked (:mod:`~accelcal.calib.stages.inputs`),
   features, masks, the chronological blocks, the shared fit context, the unexcited axes
   (:mod:`~accelcal.calib.stages.unexcited`);
3. :mod:`~accelcal.calib.stages.fit` -- one trainer, with its per-drive offsets;
4. :mod:`~accelcal.calib.stages.band` -- its predictive band;
5. :mod:`~accelcal.calib.stages.correct` -- the online correction of its test output;
6. :mod:`~accelcal.calib.stages.score` -- its rows, then every row's floors and excitation;
7. :mod:`~accelcal.calib.stages.info` -- the report and its ``info``.

Stages 3-6 run per trainer; what differs between the maps the trainers give is asked of the map's
kind (:mod:`accelcal.calib.kinds`), and why each stopped is one of
:data:`accelcal.calib.stop_reasons.STOP_REASONS`.
"""
