"""Stage 4 of ``calibrate``: the online correction of a model's test output (:mod:`accelcal.calib.online`):
a causal estimate of each test drive's new power-up offset, subtracted row by row, the band carrying
the estimator's sigma. The raw output is left as it is."""
from __future__ import annotations

import numpy as np

from accelcal.calib import online as _online
from accelcal.calib.model import CalibrationModel
from accelcal.calib.stages.prepare import Prepared


def method_for(model: CalibrationModel, prep: Prepared) -> str:
    """The online protocol ``model``'s test rows are under (its rows' ``online``)."""
    return prep.opts.online if model.calibrates else "none"


def correct(model: CalibrationModel, pred: np.ndarray, std: np.ndarray | None,
            prep: Prepared) -> tuple[np.ndarray, np.ndarray | None]:
    """(prediction, std) on the test rows under the call's online protocol; ``info["online"]`` of the model."""
    method = method_for(model, prep)
    if method == "none":
        return pred, std
    blocks = prep.blocks
    spans = [(blocks.test_drives[p.drive], p.rows) for p in blocks.test_parts]
    res = _online.correct_model(method, model, pred, std, spans, prep.opts.gravity, prep.new_offset)
    model.info["online"] = res.info
    return res.pred, res.std
