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

import functools
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, Sequence
import numpy as np
import torch

from accelcal.core.drive import Drive, import_table, load_drive, load_drives  # noqa: F401 (the API's loaders)
from accelcal.core.errors import BadInput
from accelcal.core.progress import progress

from accelcal.calib import drive_offsets as _offsets
from accelcal.calib import metrics, uncertainty
from accelcal.calib import levelling as _levelling
from accelcal.calib import online as _online
from accelcal.calib.features import FeatureSpec, MinMax, resolve
from accelcal.calib.fir import fir_params
from accelcal.calib.lsq import Problem
from accelcal.calib.model import CalibrationModel
from accelcal.calib.network import MLP, init_output_lsq, init_weights
from accelcal.calib.protocol import (DEFAULT_FRACTIONS, FRACTIONS_WITH_TEST, Columns, Part, check_columns, concat,
                                     ENCODER_ENDS_S, RATE_RTOL, drive_name, encoder_ends, make_parts, masked_rows, parse_axes,
                                     rates_differ,
                                     sample_rate,
                                     truth_columns, unit_of)
from accelcal.calib.registry import TRAINERS, parse_trainers
from accelcal.calib.signals import STANDARD_GRAVITY
from accelcal.calib.report import FLOOR_KEYS, NEGLIGIBLE, OPTIONAL_FLOOR_KEYS, CalibrationReport, Floor
from accelcal.calib.trainer import FitContext, Trainer


@dataclass(frozen=True)
class _Blocks:
    """The rows of one call: training and validation blocks (concatenated over the training
    drives), and the test parts with the drives they come from."""

    train_parts: list[Part]
    val_parts: list[Part]
    tr: dict[str, np.ndarray]
    va: dict[str, np.ndarray]
    test_parts: list[Part]
    test_drives: list
    te: dict[str, np.ndarray]


def calibrate(train: Sequence, *, trainers=("lm",), reference: str = "truth", features="paper",
              axes=("x",), test: Sequence | None = None, seed: int = 0, device: str = "cpu",
              hidden: Sequence[int] = (10,), options: dict | None = None, fractions=None,
              p0: torch.Tensor | None = None, skip: bool | None = None,
              floor: Floor | None = None, timing: str = "band", allow_other_unit: bool = False,
              with_uncertainty: bool = True, turn_on_sigma=None, online: str = "none",
              gravity: float = STANDARD_GRAVITY, drive_offsets: bool = True,
              allow_same_drive: bool = False, encoder_ends_s: float | None = None,
              level: str = "none") -> CalibrationReport:
    """Train the requested calibrators on ``train`` drives and evaluate them on test data.

    Parameters
    ----------
    train : drives (``accelcal.core.drive.Drive``) to train on; each is cut chronologically
        into train / validation (/ test, when ``test`` is None) blocks.
    trainers : names from :data:`accelcal.calib.registry.TRAINERS` or ``"all"``.
    reference : ``truth`` | ``kinematic`` | ``encoder`` (see :mod:`accelcal.calib.protocol`).
    level : ``none`` | ``gyro``: with ``reference="encoder"``, level the encoder's acceleration by the pitch
        the drive's gyro gives (:mod:`accelcal.calib.levelling`): trained on that specific force estimate
        and scored against the specific force (``info["level"]`` says what it removed per drive).
    encoder_ends_s : with ``reference="encoder"``, the first and last seconds of each training drive
        left out of training and validation (:func:`accelcal.calib.protocol.encoder_ends`); None: 1 s
        (``ENCODER_ENDS_S``), 0 keeps them; ``info["encoder_ends"]``.
    timing : ``band`` (default): train on and score against the band-limited truth (``f_band`` /
        ``a_band``, the truth through the sensor's own linear chain); ``instant``: the instantaneous
        truth at the output instant (``f_true`` / ``a_kin``), which the output lags. Drives without
        the band-limited columns fall back to the instantaneous truth, recordings without truth to
        the reference itself (``rows[*]["scored_against"]``, ``info["truth_note"]``).
    features : a preset (``paper``, ``taps``, ``full``, ``full+gyro``) or a custom spec string.
    axes : calibrated axes, e.g. ``("x",)`` (the paper's longitudinal case) or ``"xyz"``.
    test : separate drives to evaluate on (all of their rows); default: the last block of ``train``.
    seed : seeds the initial weights and the white-noise input of the ``paper`` features.
    hidden : hidden-layer sizes (tanh); the output layer is linear. For 3-axis calibration of a
        highway drive, ``features="taps", hidden=(3,)`` is the measured choice (train on one drive,
        test on another drive (another power cycle) of the same unit, dynamic truth: LM at
        0.83-1.00x the linear calibration's RMSE on x, y and z, tests/test_calib.py, slow); 10 hidden
        units overfit there.
    options : per-trainer option overrides, e.g. ``{"lm": {"damping": "marquardt"}}`` or
        ``{"lm": {"regularization": "bayes"}}`` (trainbr-style; with ``skip`` the prior is the
        linear calibration, :func:`accelcal.calib.lm.prior_weights`).
    p0 : explicit initial weights (overrides ``seed`` for the initialization).
    skip : a residual network on a linear calibration: direct input-to-output connections set to
        the least-squares linear fit on all inputs (:func:`accelcal.calib.network.init_output_lsq`; with
        delayed taps, a linear FIR calibration) and held fixed, plus hidden units that see the
        inputs clipped to the training envelope and learn only the nonlinear remainder
        (:class:`accelcal.calib.network.MLP` ``fixed_skip``, ``clamp``). Outside the training envelope
        the output extrapolates linearly. Default: on, for every feature set. ``skip=False`` is the
        paper's plain network with Nguyen-Widrow initialization (``accelcal paper`` uses it), which
        gets the envelope extension instead. Measured (benchmarks/generalize.py's 8 pairs of
        independent drives x 3 axes x weight seeds 0-2, ``paper`` features): LM / fir at most 1.11
        with the residual network, up to 3.1 with the plain one (highway, automotive, x, seed 2).
    floor : ``floor(test_drives, rows, truth_columns, train=train_drives)`` -> ``{"floor_static": [...],
        "floor_filtered": [...], "floor_blind": [...] | None, ...}`` (one value per truth column) or
        None; called with the test drives, their test rows, the truth the trainers are scored
        against and the training drives, it fills the rows' ``floor_static``, ``floor_filtered`` and
        ``floor_blind`` (None without it, or when it gives None; ``raw_beats_floor_blind`` where the
        raw output is closer to the truth than the blind floor) and ``info["floor"]`` (its other
        keys). The calibrator has no such knowledge; the evaluation layer does
        (:data:`accelcal.evaluate.oracle.oracle_floor`).
    allow_other_unit : accept ``test`` drives recorded with another sensor unit than the training
        drives (drive meta ``sensor.name`` and ``seeds.unit_seed``; recordings that do not say are not
        checked). Off by default: a calibration is of one unit, and testing it on another measures
        the unit-to-unit spread, not the calibration (a BadInput names the drive and both units).
    with_uncertainty : compute the predictive uncertainty of every model (:mod:`accelcal.calib.uncertainty`;
        rows ``sigma_mean`` / ``coverage_2sigma``, stored in the model file). False skips it
        (those keys None) where only the point estimate is wanted.

    turn_on_sigma : the turn-on-to-turn-on bias repeatability (1 sigma, m/s^2; one number or one per
        calibrated axis) from the part's datasheet, when the user has it. A new drive is a new power
        cycle whose turn-on bias no training drive showed; the fit has averaged the K training
        power cycles' biases, so a new one is off by a draw of variance sigma_to^2 (1 + 1/K), which
        the predictive band then carries (:func:`accelcal.calib.uncertainty.residual_sigma`). Without
        it that spread is estimated from the training drives alone (leave-one-drive-out offsets:
        noisy with few drives, nothing with one).

    online : the online protocol (:mod:`accelcal.calib.online`): ``none`` (the static map alone),
        ``standstill`` or ``kalman``: a causal estimate of the test drive's new power-up offset from
        what the car has (raw output, gyro, encoder counts), subtracted from every model's output
        row by row; the rows' band then carries the estimator's sigma. Needs ``turn_on_sigma`` (the
        estimator's prior) and a model with uncertainty; rows ``online``, ``info["online"]``.
    gravity : local g in m/s^2 (the online estimators' |f| = g); the standard 9.80665 by default.
    allow_same_drive : accept a ``test`` drive that is (or overlaps in time) a training drive: the same
        file, the same simulated drive (unit, scenario, seed and power-up), or a recording with the same
        first samples; a later block of the same drive (a chronological split) is not refused. Off by default (a BadInput on ``--test`` names both): its score is of rows the fit has
        seen. When allowed, every row says so (``same_drive``).
    drive_offsets : fit one offset per training power-up beside the map (default on;
        :mod:`accelcal.calib.drive_offsets`): every trainer then learns the unit, not the differences
        between the training drives' turn-on biases; the map's constant is the equal-weight mean over
        the power-ups. Each model's ``info["drive_offsets"]`` holds the fitted offsets with their std
        and, for simulated drives, the true turn-on differences. Drives of one power-up (or one
        drive): no offsets, the plain fit. False: the pooled fit of earlier versions.

    An axis whose training target moves less than the noise (the ``unexcited`` test of the rows,
    on the training rows: a straight cruise's y) identifies nothing but its offset: every model
    outputs that raw axis less the mean offset of the training rows there (rows
    ``train_unexcited``, ``info["train_unexcited"]``, :attr:`CalibrationModel.offset_only`; its
    predictive std is NaN, since the scale error it leaves is unknown).

    Every training drive must have the same sample rate (:func:`accelcal.calib.protocol.sample_rate`);
    the models record it and refuse data of another rate (``BadInput`` on field ``t (sample rate)``).
    A plain network (no skip: the ``paper`` features) gets the envelope extension of
    :mod:`accelcal.calib.envelope`: hidden units see the inputs clipped to the training envelope
    and the output continues along the ``fir`` slope beyond it; its validation rows are scored
    with that extension, so early stopping judges the network as it is applied.
    """
    t_start = time.perf_counter()
    chosen = [TRAINERS[name] for name in parse_trainers(trainers)]
    online = _online.check_method(online)
    if online != "none" and (turn_on_sigma is None or not with_uncertainty):
        raise BadInput(f"the {online} estimator needs the part's turn-on repeatability as its prior "
                       "(turn_on_sigma, --turn-on-sigma) and the models' uncertainty", field="--online")
    axes = parse_axes(axes)
    device = check_device(device)
    level = _levelling.check_level(level)
    columns = truth_columns(reference, axes, timing, level=level)   # names and timing checked before any drive is read
    ends_s = _encoder_ends_s(encoder_ends_s, reference)
    if not train:
        raise BadInput("no training drive given", field="DRIVE")
    levelled = None
    if level == "gyro":
        train, lv_train = _level(train, gravity, 0)
        test, lv_test = (None, []) if test is None else _level(test, gravity, len(train))
        levelled = {"method": level, "tau_s": _levelling.TAU_S, "train": lv_train, "test": lv_test}
    columns = truth_columns(reference, axes, timing, [*train, *(test or [])], level=level)
    hidden = tuple(int(h) for h in hidden)
    if any(h < 1 for h in hidden):
        raise BadInput(f"hidden layer sizes must be >= 1, got {list(hidden)}", field="hidden")
    spec = resolve(features, axes, seed)
    opts = _trainer_options(chosen, options)
    fr = fractions or (FRACTIONS_WITH_TEST if test else DEFAULT_FRACTIONS)
    rate = _training_rate(train)
    units = _check_units(train, test or [], allow_other_unit)
    same = _same_drives(train, test or [], allow_same_drive)
    blocks = _cut(train, test, spec, columns, axes, fr, ends_s)
    if skip is None:
        skip = True
    # With skip connections the network is a residual one on a linear calibration: the skip
    # part is the least-squares linear fit on all inputs, held fixed, and carries the
    # extrapolation; the hidden units, held to the training envelope, model what is left
    # (accelcal.calib.network.MLP, ``clamp`` and ``fixed_skip``).
    # A plain network gets the envelope clamp too, plus the linear extension beyond it
    # (accelcal.calib.envelope): without it a test drive with larger accelerations than the
    # training drive sends the tanh units where no data constrained them.
    net = MLP((spec.n_inputs, *hidden, len(axes)), skip=bool(skip), clamp=True, fixed_skip=bool(skip))
    _check_sizes(net, chosen, blocks, train, spec, axes)
    groups = ((_offsets.labels(train, blocks.train_parts), _offsets.labels(train, blocks.val_parts))
              if drive_offsets else (None, None))
    ctx, extension = _context(net, blocks, train, spec, reference, axes, seed, device, p0, groups)
    offsets, offset_temp = _offset_only_axes(blocks, axes, spec, groups[0])
    turn_on = None if turn_on_sigma is None else _online.per_axis(turn_on_sigma, axes)
    # the datasheet's turn-on repeatability: the fit averaged the K training power-ups' offsets, so a
    # new power-up is off by a draw of sigma_to^2 (1 + 1/K)
    k_drives = len(_offsets.groups(train, blocks.train_parts))
    new_offset = None if turn_on is None else turn_on * np.sqrt(1.0 + 1.0 / max(k_drives, 1))

    rows: list[dict] = []
    models: dict[str, CalibrationModel] = {}
    predictions: dict[str, np.ndarray] = {}
    for t in progress(chosen, total=len(chosen), desc="training", unit="trainer"):
        t0 = time.perf_counter()
        model = t.fit(replace(ctx, trainer=t.name), opts[t.name])
        seconds = time.perf_counter() - t0
        models[t.name] = model
        model.sample_rate_hz = rate
        # the nominal rate (a recording's 1 / median step, or its --resample rate) and the tolerance
        # within which data of another rate is accepted (accelcal.calib.protocol.RATE_RTOL)
        model.info["sample_rate_rtol"] = RATE_RTOL
        if model.kind == "mlp" and not model.skip and len(model.sizes) > 2:
            model.extension = extension
        if model.kind != "none":
            model.offset_only = offsets
            model.offset_temp = offset_temp if model.kind == "mlp" else None
            if ctx.groups is not None:
                _fit_offsets(model, ctx, blocks, train, axes)
        if with_uncertainty and model.kind != "none":
            uncertainty.fit_model(model, ctx, blocks.train_parts, blocks.val_parts, train,
                                  between_prior=None if new_offset is None else new_offset ** 2)
        pred, std, env = _test_outputs(model, blocks)
        if online != "none" and model.kind != "none":
            spans = [(blocks.test_drives[p.drive], p.rows) for p in blocks.test_parts]
            res = _online.correct_model(online, model, pred, std, spans, gravity, new_offset)
            pred, std, model.info["online"] = res.pred, res.std, res.info
        predictions[t.name] = pred
        model.info["truth"] = {"timing": columns.timing, "target": list(columns.target),
                               "scored_against": columns.scored_against}
        rows += _rows(t.name, model, pred, blocks.te, axes, seconds, columns.scored_against, std, env)
        for r in rows[-len(axes):]:
            r["online"] = online if model.kind != "none" else "none"

    found = _floors(floor, blocks, columns, train) if floor is not None else None
    for r in rows:
        for k in (*FLOOR_KEYS, *OPTIONAL_FLOOR_KEYS):
            r[k] = None if found is None or found.get(k) is None else found[k][axes.index(r["axis"])]
        r["raw_beats_floor_blind"] = (None if r["floor_blind"] is None or r["raw_rmse"] is None
                                      else bool(r["raw_rmse"] < r["floor_blind"]))
        # below the best non-causal linear filter of the TRUE parameters: the calibrator has learned
        # the drive's signal (a manoeuvre's few acceleration levels), not the sensor
        ff = r["floor_filtered"]
        r["beats_floor"] = None if ff is None or not ff > NEGLIGIBLE else bool(r["rmse"] < ff)
    _excitation(rows, blocks, axes)
    for r in rows:
        r["train_unexcited"] = bool(offsets and r["axis"] in offsets)
        r["same_drive"] = bool(same)
    tr, va, te = blocks.tr, blocks.va, blocks.te
    info = {"n_train": len(tr["t"]), "n_val": len(va["t"]), "n_test": len(te["t"]), "fractions": list(fr),
            "network": list(net.sizes), "skip": net.skip, "n_params": net.n_params, "seed": int(seed),
            "device": str(device), "test_drives": "separate" if test else "last block",
            "timing": columns.timing, "scored_against": columns.scored_against,
            "truth_columns": list(columns.truth), "target_columns": list(columns.target),
            "truth_note": columns.note, "sample_rate_hz": rate,
            "units": [list(u) for u in units], "allow_other_unit": bool(allow_other_unit),
            "same_drive": [list(p) for p in same],
            "masked_rows": {k: v for k, v in ((drive_name(d, i), masked_rows(d, spec, axes))
                                              for i, d in enumerate([*train, *(test or [])])) if v},
            "attitude": _attitude(train, reference, axes),
            "level": levelled,
            "encoder_ends": None if not ends_s else {
                "seconds": ends_s, "rows": {drive_name(d, i): int((~encoder_ends(d, columns, ends_s)).sum())
                                            for i, d in enumerate(train)}},
            "envelope_extension": extension is not None and not net.skip,
            "train_unexcited": "".join(sorted(offsets or {})),
            "turn_on_sigma": None if turn_on is None else turn_on.tolist(),
            "drive_offsets": bool(drive_offsets), "power_ups": 1 if ctx.groups is None else int(ctx.groups.max()) + 1,
            "offsets": {n: m.info["drive_offsets"] for n, m in models.items() if "drive_offsets" in m.info} or None,
            "online": online,
            "out_of_envelope_pct": {r["trainer"]: r["out_of_envelope_pct"] for r in rows},
            "floor": None if found is None else {k: v for k, v in found.items() if k not in FLOOR_KEYS},
            "wall_s": time.perf_counter() - t_start}
    test_signals = {"t": te["t"], "truth": te["E"], "raw": te["raw"], "predictions": predictions,
                    "reference": te["T"]}
    return CalibrationReport(rows, models, axes, reference, spec.to_dict(), test_signals, info)


def _trainer_options(chosen: Sequence[Trainer], options: Mapping | None) -> dict[str, Any]:
    """Each chosen trainer's options object; every key of ``options`` must name a registered trainer."""
    options = dict(options or {})
    unknown = [k for k in options if k not in TRAINERS]
    if unknown:
        raise BadInput(f"options given for unknown trainer {unknown[0]!r}", field="options")
    return {t.name: t.make_options(options.get(t.name)) for t in chosen}


def check_device(device) -> str:
    """The torch device a fit runs on: ``cpu``, ``cuda`` or ``cuda:N``; BadInput (exit 2) for any other
    name and for CUDA where this torch build or machine has none (the default install is a CPU build)."""
    name = str(device)
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        raise BadInput(f"unknown torch device {name!r} (use cpu or cuda)", field="--device") from None
    if dev.type not in ("cpu", "cuda"):
        raise BadInput(f"device {name!r} is not supported (use cpu or cuda)", field="--device")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            build = "a CPU-only build" if torch.version.cuda is None else f"built for CUDA {torch.version.cuda}"
            raise BadInput(f"{name!r} asked for, but no CUDA GPU is available (torch {torch.__version__}, {build}); "
                           "use --device cpu", field="--device")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise BadInput(f"{name!r} asked for, but this machine has {torch.cuda.device_count()} CUDA device(s)",
                           field="--device")
    return name


def _attitude(train, reference: str, axes) -> dict | None:
    """Against the kinematic or the encoder reference: per training drive, the apparent scale of the
    specific force on the kinematic acceleration of each calibrated axis and the body's pitch and roll
    gradients, from the drive's metadata (a simulated drive's ``meta["attitude"]``, which
    ``accelcal.sim.vehicle.attitude`` measures from its pose): the part of a fitted scale that is
    gravity through the car's attitude. None for the truth reference, or when no drive carries it."""
    if reference not in ("kinematic", "encoder"):
        return None
    out = {}
    for i, d in enumerate(train):
        att = (getattr(d, "meta", None) or {}).get("attitude")
        if not isinstance(att, dict) or not isinstance(att.get("apparent_scale"), list):
            continue
        scale = att["apparent_scale"]
        out[drive_name(d, i)] = {"apparent_scale": {a: scale["xyz".index(a)] for a in axes},
                                 "pitch_gradient_deg_per_g": att.get("pitch_gradient_deg_per_g"),
                                 "roll_gradient_deg_per_g": att.get("roll_gradient_deg_per_g")}
    return out or None


def _level(drives, gravity: float, first: int):
    """The drives with the levelled encoder column, and what levelling did to each (name, pitch, correction)."""
    out, what = [], []
    for i, d in enumerate(drives):
        where = drive_name(d, first + i)
        ld, info = _levelling.level(d, gravity, where)
        out.append(ld)
        what.append({"drive": where, **info})
    return out, what


def _encoder_ends_s(value, reference: str) -> float:
    """The validated ``encoder_ends_s``: 0 unless the encoder is the reference; None -> ``ENCODER_ENDS_S``."""
    if value is None:
        return ENCODER_ENDS_S if reference == "encoder" else 0.0
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise BadInput(f"must be a number of seconds >= 0, got {value!r}", field="--encoder-ends")
    return float(value) if reference == "encoder" else 0.0


def _cut(train, test, spec: FeatureSpec, columns: Columns, axes, fractions, ends_s: float = 0.0) -> _Blocks:
    """Features and targets of every drive, cut into blocks (separate ``test`` drives: all their rows)."""
    parts = [make_parts(d, i, spec, columns, axes, fractions, ends_s=ends_s) for i, d in enumerate(train)]
    if test:
        test_parts = [make_parts(d, j, spec, columns, axes, (1.0, 0.0, 0.0), skip_warmup=False)[0]
                      for j, d in enumerate(test)]
        test_drives = list(test)
    else:
        test_parts = [p[2] for p in parts]
        test_drives = list(train)
    return _Blocks([p[0] for p in parts], [p[1] for p in parts], concat([p[0] for p in parts]),
                   concat([p[1] for p in parts]),
                   test_parts, test_drives, concat(test_parts))


def _check_sizes(net: MLP, chosen: Sequence[Trainer], blocks: _Blocks, train, spec: FeatureSpec, axes) -> None:
    n_train, n_out = len(blocks.tr["t"]), net.n_out
    # a linear calibration has 4 coefficients per output (3 axes and an offset)
    need = net.n_params if any(t.shared_network for t in chosen) else 4 * n_out
    if n_train * n_out < need:
        left = sum(masked_rows(d, spec, axes) for d in train)
        why = (f"; {left} rows were left out because a raw axis sits at its rail (clipped: the part's range is "
               "too small for the drive)" if left else "")
        raise BadInput(f"{n_train} training samples x {n_out} outputs are too few for the "
                       f"{net.n_params} parameters of a {net.sizes} network (need at least as many residuals "
                       f"as parameters){why}", source=drive_name(train[0], 0), field="rows")
    if len(blocks.te["t"]) == 0:
        raise BadInput("the test block is empty (drive too short); give --test DRIVE or a longer drive",
                       source=drive_name(train[0], 0), field="rows")


def _context(net: MLP, blocks: _Blocks, train, spec: FeatureSpec, reference: str, axes, seed: int, device,
             p0: torch.Tensor | None, groups=(None, None)) -> FitContext:
    """Normalization on training rows only (the test data must not leak into it), the problems,
    and the initial weights every network trainer starts from. ``groups``: the power-up labels of
    the training and the validation rows (per-drive offsets, :mod:`accelcal.calib.drive_offsets`;
    the validation rows are scored about their own drives' offsets too, which are those of the
    training rows before them: the same power-up)."""
    tr, va = blocks.tr, blocks.va
    lab, lab_val = groups
    x_norm = MinMax.fit(tr["X"])
    y_norm = MinMax.fit(tr["T"])
    train_problem = Problem(net, x_norm.forward(tr["X"]), y_norm.forward(tr["T"]), device=device, groups=lab)
    extension = None
    if not net.skip and len(net.sizes) > 2:
        extension = _extension_slope(net, spec, train_problem, lab)
    val_problem = None
    if len(va["t"]):
        Zv, Tv = x_norm.forward(va["X"]), y_norm.forward(va["T"])
        if extension is not None:
            # the network's validation output is then f(clip z) + L (z - clip z): scoring f(clip z)
            # against T - L (z - clip z) is the same residual without touching the trainers
            Tv = Tv - (Zv - np.clip(Zv, -1.0, 1.0)) @ extension.T
        val_problem = Problem(net, Zv, Tv, device=device, groups=lab_val)
    if p0 is None:
        p0 = init_weights(net, torch.Generator().manual_seed(int(seed)))
        if net.skip:
            p0 = init_output_lsq(net, p0, _offsets.within(train_problem.X, lab), _offsets.within(train_problem.T, lab))
    elif tuple(p0.shape) != (net.n_params,):
        raise BadInput(f"initial weights have shape {tuple(p0.shape)}, expected ({net.n_params},)", field="p0")
    ctx = FitContext(trainer="", axes=axes, reference=reference, feature_spec=spec.to_dict(), net=net, p0=p0,
                     train=train_problem, val=val_problem, x_norm=x_norm, y_norm=y_norm, targets=tr["T"],
                     raw3=functools.cache(lambda: _raw3(train, blocks.train_parts)), groups=lab)
    return ctx, extension


def _fit_offsets(model: CalibrationModel, ctx: FitContext, blocks: _Blocks, train, axes) -> None:
    """The fitted per-drive offsets of ``model`` from its training residuals; the map's constant moves to
    their equal-weight gauge (:func:`accelcal.calib.drive_offsets.offsets`); ``info["drive_offsets"]``."""
    parts = [p for p in blocks.train_parts if len(p.t)]
    X = np.concatenate([model.inputs(train[p.drive])[p.rows] for p in parts], axis=0)
    fit = _offsets.offsets(blocks.tr["T"] - model.predict_inputs(X), ctx.groups)
    raw3 = ctx.raw3() if model.kind == "linear" else None
    fit = _offsets.with_map_part(fit, uncertainty.offset_map_var(model, X, ctx.groups,
                                                                 fit.within * np.sqrt(fit.inflation), raw3))
    model.shift_output(fit.shift)
    if model.offset_only:     # y = raw - offset there: its constant is the offset
        model.offset_only = {a: v - float(fit.shift[axes.index(a)]) for a, v in model.offset_only.items()}
    model.info["drive_offsets"] = _offsets.summary(fit, train, blocks.train_parts, axes)


def _extension_slope(net: MLP, spec: FeatureSpec, train_problem: Problem, lab=None) -> np.ndarray:
    """L (n_out, n_in, normalized units) of a plain network's continuation beyond the envelope: the
    least-squares affine fit of the training targets on the current raw samples a_o(k) alone
    (:func:`accelcal.calib.fir.fir_params` on those columns; 0 for delayed taps and n(k)),
    i.e. the static gain (:mod:`accelcal.calib.envelope` says why not the taps' weights)."""
    cols = np.array([c.startswith("a_raw_") and c.endswith("(k)") for c in spec.columns])
    L = np.zeros((net.n_out, net.n_in))
    if cols.any():
        sub = fir_params(_offsets.within(train_problem.X[:, torch.as_tensor(cols)], lab),
                         _offsets.within(train_problem.T, lab))
        L[:, cols] = sub[:net.n_out * int(cols.sum())].view(net.n_out, int(cols.sum())).cpu().numpy()
    return L


def _rows(name: str, model: CalibrationModel, pred: np.ndarray, te: dict, axes, seconds: float,
          scored_against: str, std: np.ndarray | None = None, env: dict | None = None) -> list[dict]:
    cal = metrics.rmse(te["E"], pred)
    raw = metrics.rmse(te["E"], te["raw"])
    mx = metrics.max_error(te["E"], pred)
    cover = None if std is None else uncertainty.coverage(te["E"], pred, std)
    return [{"trainer": name, "axis": a, "rmse": float(cal[k]), "raw_rmse": float(raw[k]),
             "reduction_pct": _finite(metrics.reduction_pct(raw[k], cal[k])),
             "floor_static": None, "floor_filtered": None, "max_error": float(mx[k]),
             "iterations": int(model.iterations), "seconds": float(seconds), "stop_reason": model.stop_reason,
             "scored_against": scored_against,
             "out_of_envelope_pct": None if env is None else float(env["pct"]),
             "out_of_envelope_inputs": None if env is None else env["inputs"],
             "sigma_mean": None if std is None else _finite(std[:, k].mean()),
             "coverage_2sigma": None if cover is None else _finite(cover[k])} for k, a in enumerate(axes)]


def _training_rate(train) -> float | None:
    """The training drives' common sample rate (BadInput naming the first that differs)."""
    rates = [(drive_name(d, i), sample_rate(d)) for i, d in enumerate(train)]
    known = [(w, r) for w, r in rates if r is not None]
    if not known:
        return None
    for w, r in known[1:]:
        if rates_differ(r, known[0][1]):
            raise BadInput(f"sample rate {r:.6g} Hz differs from {known[0][1]:.6g} Hz of {known[0][0]} "
                           "(train on drives of one rate)", source=w, field="t (sample rate)")
    return float(known[0][1])


def _check_units(train, test, allow_other_unit: bool) -> list[tuple[str, int]]:
    """The training drives' sensor units; BadInput for a test drive of another unit unless allowed."""
    units = list(dict.fromkeys(u for u in map(unit_of, train) if u is not None))
    if allow_other_unit or not units:
        return units
    for j, d in enumerate(test):
        u = unit_of(d)
        if u is not None and u not in units:
            have = ", ".join(f"{n} unit {s}" for n, s in units)
            raise BadInput(f"test drive is from {u[0]} unit {u[1]}, the training drives from {have}: a calibration "
                           "is of one unit (pass --allow-other-unit to measure it on another anyway)",
                           source=drive_name(d, j), field="--test")
    return units


def _identity(drive) -> tuple:
    """What makes two drives the same drive: a simulated drive's seeds (unit, scenario key, seed,
    power-up: the same noise and turn-on, whatever the duration), a recording's first samples."""
    seeds = (getattr(drive, "meta", None) or {}).get("seeds")
    if isinstance(seeds, dict) and "power_up" in seeds:
        return ("sim", seeds.get("unit_seed"), seeds.get("scenario"), seeds.get("seed"), seeds.get("power_up"))
    head = [np.asarray(drive[c], dtype=np.float64)[:64].tobytes() for c in ("t", "a_raw_x", "a_raw_y", "a_raw_z")
            if c in drive]
    return ("data", *head)


def _same_drives(train, test, allow: bool) -> list[tuple[int, int]]:
    """(test index, training index) of every test drive that is a training drive; BadInput unless allowed."""
    out = []
    ids = [_identity(d) for d in train]
    for j, d in enumerate(test):
        for i, t in enumerate(train):
            same_file = (getattr(d, "path", None) is not None and getattr(t, "path", None) is not None
                         and Path(d.path).resolve() == Path(t.path).resolve())
            # a later block of the same drive (a chronological split) is not the same rows
            overlap = float(d["t"][0]) <= float(t["t"][-1]) and float(t["t"][0]) <= float(d["t"][-1])
            if (same_file or _identity(d) == ids[i]) and overlap:
                if not allow:
                    raise BadInput(f"test drive {drive_name(d, j)} is the training drive {drive_name(t, i)} (the same "
                                   "unit, scenario, seed and power-up, or the same samples): its score would be of rows "
                                   "the fit has seen. Test on another drive (e.g. --seed N+1), or pass "
                                   "--allow-same-drive to score it anyway (every row then says same_drive)",
                                   source=drive_name(d, j), field="--test")
                out.append((j, i))
    return out


def _test_outputs(model: CalibrationModel, blocks: _Blocks):
    """Predictions, predictive std (None without) and envelope summary (None without) on the test rows."""
    X = np.concatenate([model.inputs(d)[p.rows] for d, p in zip(blocks.test_drives, blocks.test_parts)], axis=0)
    return model.predict_inputs(X), model.std_inputs(X), model.envelope_inputs(X)


def _offset_only_axes(blocks: _Blocks, axes, spec: FeatureSpec, labels=None) -> tuple[dict | None, dict | None]:
    """({axis: offset}, {axis: [slope, reference]} or None) for each axis whose training target's
    spread about its mean is below the raw output's white-noise level (first differences, as
    :func:`_excitation` on the test rows).

    The offset is ``mean(raw - target)``. Where the features read the temperature, the axis's bias
    drift is identified although its scale is not: ``raw - target = offset + slope (temp - ref)`` by
    least squares, the slope from the variation within each training power-up when ``labels`` (the
    per-drive offsets' row labels) are given (Frisch-Waugh-Lovell, as the closed-form trainers fit),
    ``ref`` the training rows' mean temperature; an axis whose temperature never moves gets no slope.
    Motion on the other axes that leaks in through cross-axis terms and happens to correlate with the
    warm-up moves the slope (the axis has no cross-axis terms to take it: measured ~10 % on z of a
    straight drive of a 1 % cross-axis part that warms early in the drive)."""
    parts = [p for p in blocks.train_parts if len(p.t) > 1]
    if not parts:
        return None, None
    sq = sum((np.diff(p.raw, axis=0) ** 2).sum(axis=0) for p in parts)
    white = np.sqrt(sq / (2.0 * sum(len(p.t) - 1 for p in parts)))
    tr = blocks.tr
    spread = tr["T"].std(axis=0)
    flat = [k for k in range(len(axes)) if spread[k] < max(white[k], NEGLIGIBLE)]
    if not flat:
        return None, None
    d = tr["raw"] - tr["T"]
    out = {axes[k]: float(d[:, k].mean()) for k in flat}
    if not spec.temperature:
        return out, None
    col = spec.columns.index("temp")
    temp = np.concatenate([p.X[:, col] for p in blocks.train_parts], axis=0)
    ref = float(temp.mean())
    x = temp - ref
    w = _offsets.within(np.column_stack([x, d]), labels)
    w = w - w.mean(axis=0)
    xc, dc = w[:, 0], w[:, 1:]
    sxx = float(xc @ xc)
    if not sxx > 1e-12 * len(x):      # the temperature never moved within a power-up
        return out, None
    terms = {}
    for k in flat:
        slope = float(xc @ dc[:, k]) / sxx
        out[axes[k]] = float((d[:, k] - slope * x).mean())
        terms[axes[k]] = [slope, ref]
    return out, terms


def _excitation(rows: list[dict], blocks: _Blocks, axes) -> None:
    """``truth_rms``, ``noise_rms``, ``noise_source`` and ``unexcited`` of every row (module docstring)."""
    te = blocks.te
    truth_rms = te["E"].std(axis=0)
    parts = [p for p in blocks.test_parts if len(p.t) > 1]
    sq = sum((np.diff(p.raw, axis=0) ** 2).sum(axis=0) for p in parts)
    n = sum(len(p.t) - 1 for p in parts)
    white = np.sqrt(sq / (2.0 * n)) if n else np.full(len(axes), np.nan)
    for r in rows:
        k = axes.index(r["axis"])
        fs = r.get("floor_static")
        use_floor = fs is not None and fs > NEGLIGIBLE
        noise = float(fs) if use_floor else _finite(white[k])
        r["truth_rms"] = float(truth_rms[k])
        r["noise_rms"] = noise
        r["noise_source"] = "floor_static" if use_floor else "raw_diff"
        r["unexcited"] = bool(noise is not None and r["truth_rms"] < max(noise, NEGLIGIBLE))


def _finite(v) -> float | None:
    """JSON-safe number: None where the value is undefined (e.g. reduction vs a zero raw RMSE)."""
    v = float(v)
    return v if np.isfinite(v) else None


def _raw3(drives, train_parts: Sequence[Part]) -> np.ndarray:
    """3-axis raw output of the training rows (the linear calibration uses all three axes)."""
    out = []
    for d, p in zip(drives, train_parts):
        check_columns(d, ["a_raw_x", "a_raw_y", "a_raw_z"], where=drive_name(d, p.drive))
        out.append(d.stack("a_raw")[p.rows])
    return np.concatenate(out, axis=0)


def _runs(rows) -> list[slice]:
    """``rows`` (a slice, or row indices where some were left out) as contiguous slices: the floors'
    filters run over contiguous rows."""
    if isinstance(rows, slice):
        return [rows]
    rows = np.asarray(rows)
    cut = np.flatnonzero(np.diff(rows) != 1) + 1
    return [slice(int(r[0]), int(r[-1]) + 1) for r in np.split(rows, cut) if len(r)]


def _floors(floor: Floor, blocks: _Blocks, columns: Columns, train) -> dict | None:
    """The hook's floors over the test rows (one float per calibrated axis), or None if it has none."""
    keep = [(d, sl) for d, p in zip(blocks.test_drives, blocks.test_parts) if len(p.t) for sl in _runs(p.rows)]
    if not keep:
        return None
    found = floor([d for d, _ in keep], [r for _, r in keep], list(columns.truth), train=train)
    if found is None or any(found.get(k) is None for k in FLOOR_KEYS):
        return None
    out = dict(found)
    for k in (*FLOOR_KEYS, *OPTIONAL_FLOOR_KEYS):
        if k not in FLOOR_KEYS and found.get(k) is None:
            out[k] = None
            continue
        vals = [float(v) for v in found[k]]
        if len(vals) != len(columns.truth):
            raise ValueError(f"floor hook gave {len(vals)} {k} values for {len(columns.truth)} truth columns")
        out[k] = [_finite(v) for v in vals]
    return out


def apply(model: CalibrationModel, drive, online: str = "none", gravity: float = STANDARD_GRAVITY) -> dict[str, np.ndarray]:
    """Run ``model`` on ``drive``: columns ``t``, ``a_cal_<axis>`` and, for a model with uncertainty,
    ``a_cal_<axis>_std`` (the per-sample predictive std, :mod:`accelcal.calib.uncertainty`) (for
    ``accelcal apply``). With ``online`` (:mod:`accelcal.calib.online`) the output is corrected by the
    causal estimate of the drive's power-up offset, which ``bias_est_<axis>`` and
    ``bias_est_<axis>_std`` hold per row."""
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


