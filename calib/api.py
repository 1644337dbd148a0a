"""The calibration API: ``calibrate(drives, ...)`` -> :class:`CalibrationReport`.

One call builds the features, cuts the drives into chronological blocks
(:mod:`accelcal.calib.protocol`), fits the normalization on the training block only,
draws ONE set of initial weights (``torch.Generator`` seeded with ``seed``) that
every network trainer starts from, trains each requested trainer, and evaluates
all of them on the same test rows against the truth (:mod:`accelcal.calib.metrics`).

Trainers are those of :mod:`accelcal.calib.registry`: ``lm`` (Levenberg-Marquardt,
:mod:`accelcal.calib.lm`), ``gn`` (Gauss-Newton, the paper's "Newton"), ``gd`` (gradient
descent), ``adam``, ``linear`` (bias + scale + misalignment by least squares), ``fir`` (least
squares on exactly the network's inputs), ``none`` (raw output); each is called the same way (:class:`accelcal.calib.trainer.Trainer`).

Every trainer is trained on and scored against the truth chosen by ``reference`` and ``timing``
(:func:`accelcal.calib.protocol.truth_columns`: by default the band-limited truth ``f_band`` /
``a_band``, what a perfect unit of the part would output). Rows report, per trainer and axis, on
the test rows: ``rmse`` (paper eq. 15) against that truth, ``raw_rmse`` of the uncalibrated output
against the same truth, ``reduction_pct``, ``floor_static`` and ``floor_filtered`` (the floors of
the ``floor`` hook against the same truth on the same rows, e.g. :data:`accelcal.evaluate.oracle.oracle_floor`
for simulated drives: the deterministic errors undone with the TRUE unit parameters, and the best
non-causal linear filter of that; None without ``floor`` and for recordings), ``max_error``,
``iterations`` (epochs run), ``seconds`` (training wall time), ``stop_reason`` and ``scored_against``
(the truth's column prefix, e.g. ``f_band``; ``info["truth_note"]`` says why when it is not the
one asked for).

Guard rails (issue 16), per row as well: ``out_of_envelope_pct`` (% of the test rows with a network
input outside the training envelope, :mod:`accelcal.calib.envelope`; None for ``linear`` and
``none``, which have no envelope: both are affine in the raw output everywhere), ``truth_rms`` (RMS
of the test truth about its mean), ``noise_rms`` (what it is compared with: ``floor_static`` where
the floor hook gives one above :data:`NEGLIGIBLE`, else the white-noise level of the raw output on
the test rows from first differences, std(diff a_raw) / sqrt(2) (the signal's own change between
two samples at the output rate is far smaller on a vehicle; ``noise_source`` says which)),
``unexcited`` (truth_rms < noise_rms: the axis's truth moves less than the noise, a constant wins
there, and :meth:`CalibrationReport.headline` leaves the row out), ``sigma_mean`` (mean predicted
per-sample std on the test rows, :mod:`accelcal.calib.uncertainty`; None for ``none``) and
``coverage_2sigma`` (fraction of the test truth inside prediction +/- 2 sigma).
"""
from __future__ import annotations

import time
from typing import Sequence

import numpy as np
import torch

from accelcal.core.drive import Drive, import_table, load_drive, load_drives  # noqa: F401 (the API's loaders)
from accelcal.core.progress import progress

from accelcal.calib import online as _online
from accelcal.calib.model import CalibrationModel
from accelcal.calib.report import CalibrationReport, Floor
from accelcal.calib.signals import STANDARD_GRAVITY
from accelcal.calib.stages.band import band
from accelcal.calib.stages.correct import correct
from accelcal.calib.stages.fit import fit
from accelcal.calib.stages.info import report
from accelcal.calib.stages.options import CalibrateOptions, check_device  # noqa: F401 (re-exported)
from accelcal.calib.stages.prepare import prepare
from accelcal.calib.stages.score import finish, score, test_outputs
from accelcal.calib.stages.unexcited import offset_only_axes as _offset_only_axes  # noqa: F401 (benchmarks/cold_start.py)


def calibrate(train: Sequence, *, trainers=("lm",), reference: str = "truth", features="paper",
              axes=("x",), test: Sequence | None = None, seed: int = 0, device: str = "cpu",
              hidden: Sequence[int] = (10,), options: dict | None = None, fractions=None,
              p0: torch.Tensor | None = None, skip: bool | None = None,
              floor: Floor | None = None, timing: str = "band", allow_other_unit: bool = False,
              with_uncertainty: bool = True, turn_on_sigma=None, online: str = "none",
              gravity: float = STANDARD_GRAVITY, drive_offsets: bool = True,
              allow_same_drive: bool = False, encoder_ends_s: float | None = None,
              level: str = "none", split=None, score_band=None, fit_band=None,
              constant: str = "reference") -> CalibrationReport:
    """Train the requested calibrators on ``train`` drives and evaluate them on test data.

    ``train``: drives (``accelcal.core.drive.Drive``) to train on; each is cut chronologically into
    train / validation (/ test, when ``test`` is None) blocks. ``test``: separate drives to evaluate on
    (all of their rows); default: the last block of ``train``. Every other keyword is a field of
    :class:`accelcal.calib.stages.options.CalibrateOptions`, which documents it.

    Every training drive must have the same sample rate (:func:`accelcal.calib.protocol.sample_rate`);
    the models record it and refuse data of another rate (``BadInput`` on field ``t (sample rate)``).
    A plain network (no skip: the ``paper`` features) gets the envelope extension of
    :mod:`accelcal.calib.envelope`; its validation rows are scored with that extension, so early
    stopping judges the network as it is applied. An axis the training rows leave unexcited is
    calibrated by its offset alone (:mod:`accelcal.calib.stages.unexcited`).

    The stages (:mod:`accelcal.calib.stages`): the options checked, the data prepared once, then per
    trainer its fit, band, online correction and rows; then every row's floors, and the report.
    """
    t_start = time.perf_counter()
    given = locals()     # the keywords as called: one typed record, checked once, for every stage
    opts = CalibrateOptions(**{k: given[k] for k in CalibrateOptions.names()}).checked()
    prep = prepare(train, test, opts)
    rows: list[dict] = []
    models: dict[str, CalibrationModel] = {}
    predictions: dict[str, np.ndarray] = {}
    for t in progress(opts.chosen, total=len(opts.chosen), desc="training", unit="trainer"):
        model, seconds = fit(t, prep)
        band(model, prep)
        pred, std, env = test_outputs(model, prep.blocks)
        pred, std = correct(model, pred, std, prep)
        models[t.name], predictions[t.name] = model, pred
        rows += score(t.name, model, pred, std, env, seconds, prep)
    found = finish(rows, prep)
    return report(prep, rows, models, predictions, found, t_start)


def apply(model: CalibrationModel, drive, online: str = "none", gravity: float = STANDARD_GRAVITY,
          allow_other_unit: bool = False) -> dict[str, np.ndarray]:
    """Run ``model`` on ``drive``: columns ``t``, ``a_cal_<axis>`` and, for a model with uncertainty,
    ``a_cal_<axis>_std`` (the per-sample predictive std, :mod:`accelcal.calib.uncertainty`) (for
    ``accelcal apply``). With ``online`` (:mod:`accelcal.calib.online`) the output is corrected by the
    causal estimate of the drive's power-up offset, which ``bias_est_<axis>`` and
    ``bias_est_<axis>_std`` hold per row. A drive of another sensor unit than the model's training
    drives is refused unless ``allow_other_unit`` (:meth:`CalibrationModel.check_unit`), as
    ``calibrate`` refuses such a test drive."""
    model.check_unit(drive, allow_other_unit)
    y, std = model.predict_with_std(drive)
    if _online.check_method(online) != "none":
        res = _online.correct_model(online, model, y, std, [(drive, slice(None))], gravity)
        y, std = res.pred, res.std
    out = {"t": np.asarray(drive["t"], dtype=np.float64)}
    if online != "none":
        for k, a in enumerate(model.axes):
            out[f"bias_est_{a}"], out[f"bias_est_{a}_std"] = res.bias[:, k], res.sigma[:, k]
    for k, a in enumerate(model.axes):
        out[f"a_cal_{a}"] = y[:, k]
    if std is not None:
        for k, a in enumerate(model.axes):
            out[f"a_cal_{a}_std"] = std[:, k]
    return out


