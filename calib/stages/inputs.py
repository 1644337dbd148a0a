"""The checks of the drives one ``calibrate`` call is given (part of :mod:`accelcal.calib.stages.prepare`):
one sample rate, one sensor unit, no test drive that is a training drive; and the gyro levelling of
the encoder reference (:mod:`accelcal.calib.levelling`)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from accelcal.core.drive import declared_range_g
from accelcal.core.errors import BadInput
from accelcal.core.quality import refuse_implausible

from accelcal.calib import levelling as _levelling
from accelcal.calib.protocol import drive_name, rates_differ, sample_rate, unit_of


def training_rate(train) -> float | None:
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


def check_test_rates(train, test, rate: float | None) -> None:
    """BadInput naming the test drive and both rates when a ``--test`` drive's sample rate is not the
    training drives' ``rate``: checked before the fit (a model refuses such data when it predicts,
    :meth:`accelcal.calib.model.CalibrationModel.check_rate`, and a test drive of another rate could
    otherwise first be taken for the training drive it was simulated as)."""
    if rate is None:
        return
    for j, d in enumerate(test):
        r = sample_rate(d)
        if r is not None and rates_differ(r, rate):
            raise BadInput(f"the test drive is sampled at {r:.6g} Hz, the training drives at {rate:.6g} Hz "
                           f"({drive_name(train[0], 0)}): a model's delayed inputs and noise level are per sample; "
                           "resample it (accelcal import --resample) or test on a drive of that rate",
                           source=drive_name(d, j), field="--test")


def check_plausible(drives, first: int = 0, axes=("x", "y", "z")) -> None:
    """BadInput naming drive, column, row and value for a raw axis beyond what any accelerometer outputs
    (:func:`accelcal.core.quality.refuse_implausible`: 10x the spec's declared range, else 1000 g). A
    drive file or a recording is checked when it is read (:meth:`accelcal.core.drive.Drive.load`,
    :func:`~accelcal.core.drive.import_table`); this is the same check for drives built in memory and
    handed to :func:`accelcal.calib.api.calibrate`, so no 1e300 reaches a fit (rmse inf, an overflow)."""
    for i, d in enumerate(drives):
        cols = {c: d.columns[c] for c in (f"a_raw_{a}" for a in axes) if c in d.columns}
        refuse_implausible(cols, drive_name(d, first + i), declared_range_g(d.record))


def check_units(train, test, allow_other_unit: bool) -> list[tuple[str, int]]:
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
    s = drive.record.seeds
    if s.power_up is not None:
        return ("sim", s.unit_seed, s.scenario, s.seed, s.power_up)
    head = [np.asarray(drive[c], dtype=np.float64)[:64].tobytes() for c in ("t", "a_raw_x", "a_raw_y", "a_raw_z")
            if c in drive]
    return ("data", *head)


def same_drives(train, test, allow: bool) -> list[tuple[int, int]]:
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


def level(drives, gravity: float, first: int):
    """The drives with the levelled encoder column, and what levelling did to each (name, pitch, correction)."""
    out, what = [], []
    for i, d in enumerate(drives):
        where = drive_name(d, first + i)
        ld, info = _levelling.level(d, gravity, where)
        out.append(ld)
        what.append({"drive": where, **info})
    return out, what
