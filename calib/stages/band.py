"""Stage 3 of ``calibrate``: a fitted map's predictive band (:mod:`accelcal.calib.uncertainty`; the
formula is its kind's, :mod:`accelcal.calib.kinds`). The raw output has none."""
from __future__ import annotations

from accelcal.calib import uncertainty
from accelcal.calib.model import CalibrationModel
from accelcal.calib.stages.prepare import Prepared


def band(model: CalibrationModel, prep: Prepared) -> None:
    """``unc_cov`` / ``unc_sigma`` of ``model`` unless the call skips the band (``with_uncertainty=False``);
    a new power-up's offset variance is the datasheet's when the call has it (``turn_on_sigma``)."""
    if not prep.opts.with_uncertainty or not model.calibrates:
        return
    blocks = prep.blocks
    uncertainty.fit_model(model, prep.ctx, blocks.train_parts, blocks.val_parts, prep.train,
                          between_prior=None if prep.new_offset is None else prep.new_offset ** 2)
