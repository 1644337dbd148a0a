"""Stage 1 of ``calibrate``: the drives checked, the features and targets of every row, the masks,
the chronological blocks (:mod:`accelcal.calib.protocol`), the normalization on the training block
only, ONE network and ONE set of initial weights every network trainer starts from
(:class:`accelcal.calib.trainer.FitContext`), and the axes the training rows leave unexcited.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np
import torch

from accelcal.core.errors import BadInput
from accelcal.core.record import calib_view

from accelcal.calib import drive_offsets as _offsets
from accelcal.calib import inband
from accelcal.calib import levelling as _levelling
from accelcal.calib import online as _online
from accelcal.calib.features import FeatureSpec, MinMax, resolve
from accelcal.calib.linear_part import fir_params
from accelcal.calib.lsq import Problem
from accelcal.calib.network import MLP, init_output_lsq, init_weights
from accelcal.calib.protocol import (DEFAULT_FRACTIONS, FRACTIONS_WITH_TEST, Columns, Part, check_columns, concat,
                                     drive_name, encoder_ends, make_parts, masked_rows, sample_rate,
                                     truth_columns)
from accelcal.calib.registry import TRAINERS
from accelcal.calib.stages import inputs
from accelcal.calib.stages.options import CalibrateOptions
from accelcal.calib.stages.unexcited import offset_only_axes
from accelcal.calib.trainer import FitContext, Trainer


@dataclass(frozen=True)
class Blocks:
    """The rows of one call: training and validation blocks (concatenated over the training
    drives), and the test parts with the drives they come from."""

    train_parts: list[Part]
    val_parts: list[Part]
    tr: dict[str, np.ndarray]
    va: dict[str, np.ndarray]
    test_parts: list[Part]
    test_drives: list
    te: dict[str, np.ndarray]


@dataclass(frozen=True)
class Prepared:
    """What every later stage reads: the checked options, the (levelled) drives and their blocks, the
    shared fit context, and what the call found out about the drives before any fit."""

    opts: CalibrateOptions          # checked (CalibrateOptions.checked)
    train: Sequence                 # the training drives (levelled with ``level="gyro"``)
    test: Sequence | None           # the separate test drives, or None (the last block of ``train``)
    truth_train: Sequence           # the training drives as given, truth and all: for the floor hook only
    truth_test: Sequence | None     # the test drives as given (None: the last block of ``truth_train``)
    levelled: dict | None           # what levelling did (info["level"])
    columns: Columns
    spec: FeatureSpec
    trainer_options: dict[str, Any]  # trainer name -> its options object
    fractions: tuple
    rate: float | None              # the training drives' sample rate
    units: list                     # the training drives' sensor units
    same: list                      # (test, training) index pairs of the same drive
    blocks: Blocks
    net: MLP
    ctx: FitContext
    extension: np.ndarray | None    # a plain network's slope beyond the envelope (accelcal.calib.envelope)
    offsets: dict | None            # offset-only axes: {axis: offset}
    offset_temp: dict | None        # their temperature terms: {axis: [slope, reference]}
    turn_on: np.ndarray | None      # the datasheet's turn-on sigma per axis
    new_offset: np.ndarray | None   # what a new power-up is off by: turn_on sqrt(1 + 1/K)
    score_band: tuple | None = None  # Hz: the test rows scored in this band (a drive scored against f_ref)


def prepare(train: Sequence, test: Sequence | None, opts: CalibrateOptions) -> Prepared:
    """Everything before the first fit; ``opts`` checked. BadInput for drives that do not fit the call."""
    if not train:
        raise BadInput("no training drive given", field="DRIVE")
    columns = truth_columns(opts.reference, opts.axes, opts.timing, [*train, *(test or [])], level=opts.level)
    spec = resolve(opts.features, opts.axes, opts.seed)
    # The calibrator sees each drive through its view (accelcal.core.record.calib_view): no truth column
    # but the reference and the scoring truth this call chose, no realized parameter of the unit. The
    # drives as given go only to the floor hook (the evaluation layer's oracle).
    truth_train, truth_test = list(train), (None if test is None else list(test))
    keep = (*columns.target, *columns.truth)
    train = [calib_view(d, keep=(*keep, *spec.required_columns(d))) for d in train]
    test = None if test is None else [calib_view(d, keep=(*keep, *spec.required_columns(d))) for d in test]
    levelled = None
    if opts.level == "gyro":
        train, lv_train = inputs.level(train, opts.gravity, 0)
        test, lv_test = (None, []) if test is None else inputs.level(test, opts.gravity, len(train))
        levelled = {"method": opts.level, "tau_s": _levelling.TAU_S, "train": lv_train, "test": lv_test}
    axes = opts.axes
    chosen = opts.chosen
    trainer_options = _trainer_options(chosen, opts.options)
    fr = opts.fractions or (FRACTIONS_WITH_TEST if test else DEFAULT_FRACTIONS)
    inputs.check_plausible(train, 0)
    inputs.check_plausible(test or [], len(train))
    rate = inputs.training_rate(train)
    if any(t.name != "none" for t in chosen):   # the raw output ("none") is scored at any rate
        inputs.check_test_rates(train, test or [], rate)
    units = inputs.check_units(train, test or [], opts.allow_other_unit)
    same = inputs.same_drives(train, test or [], opts.allow_same_drive)
    if opts.split is not None and (len(train) != 1 or test):
        raise BadInput("an explicit split (a cross-validation fold) cuts one training drive and takes no --test",
                       source=drive_name(train[0], 0), field="--folds")
    score_band = _score_band(columns, opts, train)
    if opts.fit_band is not None and rate is None:
        raise BadInput("--fit-band needs the drive's sample rate (a column t)", source=drive_name(train[0], 0),
                       field="--fit-band")
    blocks = _cut(train, test, spec, columns, axes, fr, opts.encoder_ends_s, opts.split)
    if opts.fit_band is not None:
        blocks = _fit_band(blocks, opts.fit_band, rate)
    # With skip connections the network is a residual one on a linear calibration: the skip
    # part is the least-squares linear fit on all inputs, held fixed, and carries the
    # extrapolation; the hidden units, held to the training envelope, model what is left
    # (accelcal.calib.network.MLP, ``clamp`` and ``fixed_skip``).
    # A plain network gets the envelope clamp too, plus the linear extension beyond it
    # (accelcal.calib.envelope): without it a test drive with larger accelerations than the
    # training drive sends the tanh units where no data constrained them.
    net = MLP((spec.n_inputs, *opts.hidden, len(axes)), skip=opts.skip, clamp=True, fixed_skip=opts.skip)
    _check_sizes(net, chosen, blocks, train, spec, axes, columns, opts.encoder_ends_s)
    groups = ((_offsets.labels(train, blocks.train_parts), _offsets.labels(train, blocks.val_parts))
              if opts.drive_offsets else (None, None))
    ctx, extension = _context(net, blocks, train, spec, opts, groups)
    offsets, offset_temp = offset_only_axes(blocks, axes, spec, groups[0])
    turn_on = None if opts.turn_on_sigma is None else _online.per_axis(opts.turn_on_sigma, axes)
    # the datasheet's turn-on repeatability: the fit averaged the K training power-ups' offsets, so a
    # new power-up is off by a draw of sigma_to^2 (1 + 1/K)
    k_drives = len(_offsets.groups(train, blocks.train_parts))
    new_offset = None if turn_on is None else turn_on * np.sqrt(1.0 + 1.0 / max(k_drives, 1))
    return Prepared(opts, train, test, truth_train, truth_test, levelled, columns, spec, trainer_options, fr, rate, units, same,
                    blocks, net, ctx, extension, offsets, offset_temp, turn_on, new_offset, score_band)


def _score_band(columns: Columns, opts: CalibrateOptions, train) -> tuple | None:
    """The band the test rows are scored in: ``opts.score_band`` where given (within f_ref's band), else
    f_ref's; None for a drive not scored against f_ref (BadInput for a ``score_band`` there)."""
    if columns.band_hz is None:
        if opts.score_band is not None:
            raise BadInput("--score-band scores against f_ref in a band; these drives are not scored against f_ref",
                           source=drive_name(train[0], 0), field="--score-band")
        return None
    if opts.score_band is None:
        return tuple(columns.band_hz)
    lo, hi = opts.score_band
    if lo < columns.band_hz[0] or hi > columns.band_hz[1]:
        raise BadInput(f"[{lo:g}, {hi:g}] Hz reaches outside f_ref's band [{columns.band_hz[0]:g}, "
                       f"{columns.band_hz[1]:g}] Hz, where the reference is not good", source=drive_name(train[0], 0),
                       field="--score-band")
    return (lo, hi)


def _fit_band(blocks: Blocks, band, rate: float) -> Blocks:
    """``blocks`` with the training and validation parts' features, targets and raw axes band-limited
    (:func:`accelcal.calib.inband.limit`, each contiguous run on its own) and cut to each run's interior
    (:func:`accelcal.calib.inband.interior`); the test parts as they are."""
    trim = inband.trim_rows(band, rate)

    def limited(parts):
        out = []
        for p in parts:
            runs = inband.part_runs([p])
            keep = inband.interior(runs, trim, len(p.t))     # each run's ends hold the filter's start-up transient
            rows = (np.arange(p.rows.start, p.rows.stop) if isinstance(p.rows, slice) else np.asarray(p.rows))[keep]
            out.append(replace(p, **{k: inband.limit(getattr(p, k), runs, band, rate)[keep] for k in ("X", "T", "raw")},
                               t=p.t[keep], rows=rows))
        return out
    tr, va = limited(blocks.train_parts), limited(blocks.val_parts)
    return replace(blocks, train_parts=tr, val_parts=va, tr=concat(tr), va=concat(va))


def _trainer_options(chosen: Sequence[Trainer], options: Mapping | None) -> dict[str, Any]:
    """Each chosen trainer's options object; every key of ``options`` must name a registered trainer."""
    options = dict(options or {})
    unknown = [k for k in options if k not in TRAINERS]
    if unknown:
        raise BadInput(f"options given for unknown trainer {unknown[0]!r}", field="options")
    return {t.name: t.make_options(options.get(t.name)) for t in chosen}


def _cut(train, test, spec: FeatureSpec, columns: Columns, axes, fractions, ends_s: float = 0.0,
         split=None) -> Blocks:
    """Features and targets of every drive, cut into blocks (separate ``test`` drives: all their rows;
    ``split``: explicit rows of the one training drive)."""
    parts = [make_parts(d, i, spec, columns, axes, fractions, ends_s=ends_s, split=split) for i, d in enumerate(train)]
    if test:
        test_parts = [make_parts(d, j, spec, columns, axes, (1.0, 0.0, 0.0), skip_warmup=False)[0]
                      for j, d in enumerate(test)]
        test_drives = list(test)
    else:
        test_parts = [p[2] for p in parts]
        test_drives = list(train)
    return Blocks([p[0] for p in parts], [p[1] for p in parts], concat([p[0] for p in parts]),
                  concat([p[1] for p in parts]),
                  test_parts, test_drives, concat(test_parts))


def _check_sizes(net: MLP, chosen: Sequence[Trainer], blocks: Blocks, train, spec: FeatureSpec, axes,
                 columns: Columns | None = None, ends_s: float = 0.0) -> None:
    n_train, n_out = len(blocks.tr["t"]), net.n_out
    network = any(t.shared_network for t in chosen)
    # a linear calibration has 4 coefficients per output (3 axes and an offset)
    need = net.n_params if network else 4 * n_out
    if n_train * n_out < need:
        left = sum(masked_rows(d, spec, axes) for d in train)
        why = (f"; {left} rows were left out because a raw axis sits at its rail (clipped: the part's range is "
               "too small for the drive)" if left else "")
        ends = [None if columns is None else encoder_ends(d, columns, ends_s) for d in train]
        cut = sum(int((~e).sum()) for e in ends if e is not None)
        if cut:   # what --encoder-ends left out, which is the likelier cause than the model's size
            rows = sum(len(e) for e in ends if e is not None)
            why += (f"; --encoder-ends {ends_s:g} left out {cut} of the {rows} rows ({ends_s:g} s at each end of "
                    "every training drive): give a smaller value or longer drives")
        what = (f"the {net.n_params} parameters of a {net.sizes} network" if network else
                f"a linear calibration's {need} coefficients (at least 4 per output: 3 axes and an offset)")
        raise BadInput(f"{n_train} training samples x {n_out} outputs are too few for {what} (need at least as "
                       f"many residuals as parameters){why}", source=drive_name(train[0], 0),
                       field="--encoder-ends" if cut else "rows")
    if len(blocks.te["t"]) == 0:
        raise BadInput("the test block is empty (drive too short); give --test DRIVE or a longer drive",
                       source=drive_name(train[0], 0), field="rows")


def _context(net: MLP, blocks: Blocks, train, spec: FeatureSpec, opts: CalibrateOptions,
             groups=(None, None)) -> tuple[FitContext, np.ndarray | None]:
    """Normalization on training rows only (the test data must not leak into it), the problems,
    and the initial weights every network trainer starts from. ``groups``: the power-up labels of
    the training and the validation rows (per-drive offsets, :mod:`accelcal.calib.drive_offsets`;
    the validation rows are scored about their own drives' offsets too, which are those of the
    training rows before them: the same power-up)."""
    tr, va = blocks.tr, blocks.va
    lab, lab_val = groups
    device, p0 = opts.device, opts.p0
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
        p0 = init_weights(net, torch.Generator().manual_seed(int(opts.seed)))
        if net.skip:
            p0 = init_output_lsq(net, p0, _offsets.within(train_problem.X, lab), _offsets.within(train_problem.T, lab))
    elif tuple(p0.shape) != (net.n_params,):
        raise BadInput(f"initial weights have shape {tuple(p0.shape)}, expected ({net.n_params},)", field="p0")
    ctx = FitContext(trainer="", axes=opts.axes, reference=opts.reference, feature_spec=spec.to_dict(), net=net,
                     p0=p0, train=train_problem, val=val_problem, x_norm=x_norm, y_norm=y_norm, targets=tr["T"],
                     raw3=functools.cache(lambda: _raw3(train, blocks.train_parts, opts.fit_band)), groups=lab,
                     inputs=tr["X"], val_inputs=va["X"] if len(va["t"]) else None,
                     val_targets=va["T"] if len(va["t"]) else None,
                     val_raw3=functools.cache(lambda: _raw3(train, blocks.val_parts, opts.fit_band)) if len(va["t"]) else None)
    return ctx, extension


def _extension_slope(net: MLP, spec: FeatureSpec, train_problem: Problem, lab=None) -> np.ndarray:
    """L (n_out, n_in, normalized units) of a plain network's continuation beyond the envelope: the
    least-squares affine fit of the training targets on the current raw samples a_o(k) alone
    (:func:`accelcal.calib.linear_part.fir_params` on those columns; 0 for delayed taps and n(k)),
    i.e. the static gain (:mod:`accelcal.calib.envelope` says why not the taps' weights)."""
    cols = np.array([c.startswith("a_raw_") and c.endswith("(k)") for c in spec.columns])
    L = np.zeros((net.n_out, net.n_in))
    if cols.any():
        sub = fir_params(_offsets.within(train_problem.X[:, torch.as_tensor(cols)], lab),
                         _offsets.within(train_problem.T, lab))
        L[:, cols] = sub[:net.n_out * int(cols.sum())].view(net.n_out, int(cols.sum())).cpu().numpy()
    return L


def _raw3(drives, train_parts: Sequence[Part], fit_band=None) -> np.ndarray:
    """3-axis raw output of the training rows (the linear calibration uses all three axes), band-limited
    as the other training inputs with ``fit_band``."""
    out = []
    for d, p in zip(drives, train_parts):
        check_columns(d, ["a_raw_x", "a_raw_y", "a_raw_z"], where=drive_name(d, p.drive))
        r = d.stack("a_raw")[p.rows]
        if fit_band is not None:
            r = inband.limit(r, inband.part_runs([p]), fit_band, sample_rate(d))
        out.append(r)
    return np.concatenate(out, axis=0)
