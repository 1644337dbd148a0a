"""The keyword arguments of :func:`accelcal.calib.api.calibrate`, typed and checked once.

:class:`CalibrateOptions` holds them with the same names and defaults; :meth:`CalibrateOptions.checked`
validates what can be checked before any drive is read (trainer names, online method, axes, device,
levelling, reference and timing, encoder ends, hidden sizes) and returns them in normal form, which
the stages (:mod:`accelcal.calib.stages`) read.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Sequence

import torch

from accelcal.core.errors import BadInput

from accelcal.calib import inband
from accelcal.calib import levelling as _levelling
from accelcal.calib import online as _online
from accelcal.calib.protocol import ENCODER_ENDS_S, parse_axes, truth_columns
from accelcal.calib.registry import TRAINERS, parse_trainers
from accelcal.calib.report import Floor
from accelcal.calib.signals import STANDARD_GRAVITY
from accelcal.calib.trainer import Trainer


#: where a fitted map's constant comes from (``constant``)
CONSTANTS = ("reference", "raw")


@dataclass(frozen=True)
class CalibrateOptions:
    """Every keyword of ``calibrate`` (what follows is its parameter documentation).

    trainers : names from :data:`accelcal.calib.registry.TRAINERS` or ``"all"``.
    reference : ``truth`` | ``kinematic`` | ``encoder`` (see :mod:`accelcal.calib.protocol`).
    features : a preset (``paper``, ``taps``, ``full``, ``full+gyro``) or a custom spec string.
    axes : calibrated axes, e.g. ``("x",)`` (the paper's longitudinal case) or ``"xyz"``.
    seed : seeds the initial weights and the white-noise input of the ``paper`` features.
    device : the torch device of the fits (:func:`check_device`).
    hidden : hidden-layer sizes (tanh); the output layer is linear. For 3-axis calibration of a
        highway drive, ``features="taps", hidden=(3,)`` is the measured choice (train on one drive,
        test on another drive (another power cycle) of the same unit, dynamic truth: LM at
        0.83-1.00x the linear calibration's RMSE on x, y and z, tests/test_calib.py, slow); 10 hidden
        units overfit there.
    options : per-trainer option overrides, e.g. ``{"lm": {"damping": "marquardt"}}`` or
        ``{"lm": {"regularization": "bayes"}}`` (trainbr-style; with ``skip`` the prior is the
        linear calibration, :func:`accelcal.calib.lm.prior_weights`).
    fractions : the chronological train / validation (/ test) fractions of each training drive
        (default :data:`accelcal.calib.protocol.DEFAULT_FRACTIONS`, or ``FRACTIONS_WITH_TEST`` with ``test``).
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
    timing : ``band`` (default): train on and score against the band-limited truth (``f_band`` /
        ``a_band``, the truth through the sensor's own linear chain); ``instant``: the instantaneous
        truth at the output instant (``f_true`` / ``a_kin``), which the output lags. Drives without
        the band-limited columns fall back to the instantaneous truth, recordings without truth to
        the reference itself (``rows[*]["scored_against"]``, ``info["truth_note"]``).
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
    gravity : local g in m/s^2 (the online estimators' |f| = g); standard gravity by default.
    drive_offsets : fit one offset per training power-up beside the map (default on;
        :mod:`accelcal.calib.drive_offsets`): every trainer then learns the unit, not the differences
        between the training drives' turn-on biases; the map's constant is the equal-weight mean over
        the power-ups. Each model's ``info["drive_offsets"]`` holds the fitted offsets with their std
        and, for simulated drives, the true turn-on differences. Drives of one power-up (or one
        drive): no offsets, the plain fit. False: the pooled fit of earlier versions.
    allow_same_drive : accept a ``test`` drive that is (or overlaps in time) a training drive: the same
        file, the same simulated drive (unit, scenario, seed and power-up), or a recording with the same
        first samples; a later block of the same drive (a chronological split) is not refused. Off by
        default (a BadInput on ``--test`` names both): its score is of rows the fit has seen. When
        allowed, every row says so (``same_drive``).
    encoder_ends_s : with ``reference="encoder"``, the first and last seconds of each training drive
        left out of training and validation (:func:`accelcal.calib.protocol.encoder_ends`); None: 1 s
        (``ENCODER_ENDS_S``), 0 keeps them; ``info["encoder_ends"]``. A value with another reference is
        refused (BadInput on ``--encoder-ends``): it would do nothing.
    split : explicit (train, val, test) row indices of the ONE training drive (no ``test``) in place of the
        chronological fractions: a fold of the blocked cross-validation (:mod:`accelcal.calib.folds`).
    score_band : (lo, hi) Hz: a drive scored against ``f_ref`` is scored in this band in place of f_ref's own
        (it must lie within it; :mod:`accelcal.calib.inband`); None: f_ref's band.
    fit_band : (lo, hi) Hz: the training (and validation) regressor and target band-limited by the same
        zero-phase filter before the fit (:mod:`accelcal.calib.inband`): a reference good only in a band
        (the wheels', a pose's) is regressed on the raw output in that band, where the raw output's
        vibration does not sit in the regressor (errors in variables: a plain least-squares gain on a
        vibrating regressor is attenuated by var(a) / (var(a) + var(vibration))); a low edge above 0 also
        keeps the constant the reference cannot see (a mount's pitch) out of the fit. None: off.
    constant : ``reference`` (default): the map's constant fitted to the reference with its gains; ``raw``:
        the gains fitted to the reference, the constant set so the output's mean on the training rows is the
        raw output's (:func:`accelcal.calib.stages.fit._raw_constant`): for a reference whose DC is not the
        sensor's (the wheels see neither the mount's pitch nor the road's grade).
    level : ``none`` | ``gyro``: with ``reference="encoder"``, level the encoder's acceleration by the pitch
        the drive's gyro gives (:mod:`accelcal.calib.levelling`): trained on that specific force estimate
        and scored against the specific force (``info["level"]`` says what it removed per drive).
    """

    trainers: Any = ("lm",)
    reference: str = "truth"
    features: Any = "paper"
    axes: Any = ("x",)
    seed: int = 0
    device: str = "cpu"
    hidden: Sequence[int] = (10,)
    options: dict | None = None
    fractions: Any = None
    p0: torch.Tensor | None = None
    skip: bool | None = None
    floor: Floor | None = None
    timing: str = "band"
    allow_other_unit: bool = False
    with_uncertainty: bool = True
    turn_on_sigma: Any = None
    online: str = "none"
    gravity: float = STANDARD_GRAVITY
    drive_offsets: bool = True
    allow_same_drive: bool = False
    encoder_ends_s: float | None = None
    level: str = "none"
    split: Any = None
    score_band: Any = None
    fit_band: Any = None
    constant: str = "reference"

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The field names: ``calibrate``'s keywords other than ``test``."""
        return tuple(f.name for f in fields(cls))

    def checked(self) -> "CalibrateOptions":
        """The options in normal form (BadInput for the first that is wrong, in this order): ``trainers``
        a tuple of names, ``online``, ``axes`` a tuple, ``device``, ``level``, ``encoder_ends_s`` the
        seconds left out (0 unless the encoder is the reference), ``hidden`` a tuple of ints and
        ``skip`` a bool (None: on). The reference and timing are checked here, their columns against
        the drives in :func:`accelcal.calib.stages.prepare.prepare`."""
        names = parse_trainers(self.trainers)
        for name in names:
            TRAINERS[name]   # imports the trainer's module now, as a bad name fails now
        online = _online.check_method(self.online)
        if online != "none" and (self.turn_on_sigma is None or not self.with_uncertainty):
            raise BadInput(f"the {online} estimator needs the part's turn-on repeatability as its prior "
                           "(turn_on_sigma, --turn-on-sigma) and the models' uncertainty", field="--online")
        axes = parse_axes(self.axes)
        device = check_device(self.device)
        level = _levelling.check_level(self.level)
        truth_columns(self.reference, axes, self.timing, level=level)   # names and timing, before any drive is read
        ends_s = _encoder_ends_s(self.encoder_ends_s, self.reference)
        hidden = tuple(int(h) for h in self.hidden)
        if any(h < 1 for h in hidden):
            raise BadInput(f"hidden layer sizes must be >= 1, got {list(hidden)}", field="hidden")
        if self.constant not in CONSTANTS:
            raise BadInput(f"{self.constant!r} is not one of {', '.join(CONSTANTS)}", field="--constant")
        score_band = None if self.score_band is None else inband.check_band(self.score_band, "--score-band")
        fit_band = None if self.fit_band is None else inband.check_band(self.fit_band, "--fit-band")
        return replace(self, trainers=names, online=online, axes=axes, device=device, level=level,
                       encoder_ends_s=ends_s, hidden=hidden, skip=True if self.skip is None else bool(self.skip),
                       score_band=score_band, fit_band=fit_band)

    @property
    def chosen(self) -> list[Trainer]:
        """The Trainers of ``trainers`` (checked options: a tuple of names), in order."""
        return [TRAINERS[name] for name in self.trainers]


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


def _encoder_ends_s(value, reference: str) -> float:
    """The validated ``encoder_ends_s``: None -> ``ENCODER_ENDS_S`` with the encoder reference, else 0; a
    value with another reference is a BadInput (it would do nothing)."""
    if value is None:
        return ENCODER_ENDS_S if reference == "encoder" else 0.0
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise BadInput(f"must be a number of seconds >= 0, got {value!r}", field="--encoder-ends")
    if reference != "encoder":
        # only the encoder's smoothing derivative is off at a drive's ends: a value here would be ignored
        raise BadInput(f"{value:g} s leaves the ends of the encoder reference out of training; with reference "
                       f"{reference!r} it does nothing (give reference encoder, or leave it out)",
                       field="--encoder-ends")
    return float(value)
