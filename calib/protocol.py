"""Data protocol: which column is the training target, which is the truth, and how a
drive is cut into training / validation / test blocks.

Blocks are chronological and contiguous (train = the first 70 %, validation the
next 15 %, test the last 15 % of each drive; or, with separate test drives, 85 /
15 / 0 on the training drives). A random split of a time series would put
samples in the test set whose neighbours (a fraction of a second away, with
nearly the same value, the same temperature and the same slowly drifting bias)
are in the training set: the test error would measure interpolation between
correlated samples, not calibration of data the model has not seen, and the
``a_o(k-1)`` input would even leak the training samples themselves. A
chronological split also exposes drift and temperature extrapolation, which a
deployed calibration faces.

References (training targets) and the truth each one is scored against, by ``timing``
(:func:`truth_columns`, the one place that maps them):

* ``band`` (the default): the band-limited truth, ``f_band_<axis>`` / ``a_band_<axis>``: the
  instantaneous truth passed through the sensor's own linear chain (decimating average and
  anti-alias low-pass, no error term), i.e. what a perfect unit of the part would output;
* ``instant``: the instantaneous truth at the output instant, ``f_true_<axis>`` / ``a_kin_<axis>``
  (which the output lags by the chain's group delay).

* ``truth``     -> trained on and scored against the specific force (``f_band`` / ``f_true``):
  sensor-level calibration;
* ``kinematic`` -> the vehicle acceleration without gravity (``a_band`` / ``a_kin``: what navigation
  wants; pitch and road grade make it differ from specific force);
* ``encoder``   -> trained on ``a_enc`` (longitudinal acceleration from the wheel encoder: the paper's
  practical case, x axis only), scored against ``a_band_x`` / ``a_kin_x``, the quantity the encoder
  approximates.

* ``pose``      -> trained on ``f_ref_<axis>`` (a real drive's fused pose's specific force, any axes).

A drive without the band-limited columns (a recording, or a drive written before them) falls back
to the instantaneous truth. A real drive has no truth but its fused pose's specific force
``f_ref_<axis>`` (:mod:`accelcal.real`): every reference is then scored against ``f_ref`` in its band
(``meta["references"]["f_ref"]["band_hz"]``, else :data:`accelcal.calib.inband.DEFAULT_F_REF_BAND`),
both sides band-limited by the same zero-phase filter (:mod:`accelcal.calib.inband`,
:attr:`Columns.band_hz`). A recording without either is scored against its reference column itself.
Each fallback is stated in :attr:`Columns.note`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from accelcal.core.errors import BadInput
from accelcal.core.quality import usable_rows as _usable
from accelcal.core.units import G0
from accelcal.core.vocab import AXES, REFERENCES, TIMINGS


#: the levelled encoder's column (:mod:`accelcal.calib.levelling`; named here, where the CLI's help can
#: read it without scipy)
LEVEL_COLUMN = "a_enc_level"
#: a real drive's reference columns' prefix (the fused pose's specific force) and their band's meta key
F_REF = "f_ref"
#: Hz: the band assumed when a drive's meta lacks ``references.f_ref.band_hz`` (the value of
#: :data:`accelcal.calib.inband.DEFAULT_F_REF_BAND`, named here where the CLI reads it without scipy)
DEFAULT_F_REF_BAND = (0.0, 2.0)
DEFAULT_FRACTIONS = (0.70, 0.15, 0.15)
FRACTIONS_WITH_TEST = (0.85, 0.15, 0.0)
#: Which truth the outputs are trained on and scored against (module docstring).
#: Instantaneous truth -> its band-limited counterpart (optional drive columns).
BAND = {"f_true": "f_band", "a_kin": "a_band"}


def parse_axes(axes) -> tuple[str, ...]:
    """``"x"``, ``"xyz"``, ``"x,y"`` or a sequence -> ordered tuple of distinct axes."""
    if isinstance(axes, str):
        items = [a for a in axes.replace(",", "") if a.strip()]
    else:
        items = list(axes)
    if not items or any(a not in AXES for a in items) or len(set(items)) != len(items):
        raise BadInput(f"axes {axes!r} must be distinct letters from x, y, z", field="--axes")
    return tuple(a for a in AXES if a in items)


def reference_columns(reference: str, axes: tuple[str, ...], level: str = "none") -> tuple[list[str], list[str]]:
    """(target columns, truth columns) for ``reference`` and ``axes``, instantaneous truth
    (:func:`truth_columns` picks the band-limited one where the drives carry it). ``level="gyro"``
    (encoder only): the levelled encoder (:mod:`accelcal.calib.levelling`), a specific force, scored
    against the specific force."""
    if level != "none" and reference != "encoder":
        raise BadInput(f"--level {level} levels the encoder reference; got --reference {reference}", field="--level")
    if reference not in REFERENCES:
        raise BadInput(f"reference {reference!r} is not one of {', '.join(REFERENCES)}", field="--reference")
    if reference == "truth":
        return [f"f_true_{a}" for a in axes], [f"f_true_{a}" for a in axes]
    if reference == "kinematic":
        return [f"a_kin_{a}" for a in axes], [f"a_kin_{a}" for a in axes]
    if reference == "pose":
        return [f"{F_REF}_{a}" for a in axes], [f"{F_REF}_{a}" for a in axes]
    if axes != ("x",):
        raise BadInput(f"reference 'encoder' gives the longitudinal (x) acceleration only; axes {''.join(axes)!r} "
                       "need --reference truth or kinematic", field="--axes")
    if level == "gyro":
        return [LEVEL_COLUMN], ["f_true_x"]
    return ["a_enc"], ["a_kin_x"]


@dataclass(frozen=True)
class Columns:
    """The columns of one ``calibrate`` call: what is trained on and what is scored against."""

    target: tuple[str, ...]      # training target, one column per calibrated axis
    truth: tuple[str, ...]       # scored-against truth, one column per calibrated axis
    timing: str                  # the timing asked for (TIMINGS)
    note: str | None = None      # why the truth is not the one asked for (a fallback), or None
    has_truth: bool = True       # False: a recording, scored against its reference itself
    reference: str = ""          # the reference's name (REFERENCES), what a recording is scored against
    band_hz: tuple[float, float] | None = None   # scored in this band (f_ref's): both sides band-limited

    @property
    def scored_against(self) -> str:
        """The truth's column prefix, e.g. ``f_band``; for a recording without truth the reference's
        name (``encoder``: scored against the noisy reference itself, which the JSON must say)."""
        if not self.has_truth and self.reference:
            return self.reference
        return column_prefix(self.truth[0])


def column_prefix(column: str) -> str:
    """``f_band_x`` -> ``f_band``; a column without an axis suffix (``a_enc``) is its own prefix."""
    head, _, axis = column.rpartition("_")
    return head if head and axis in AXES else column


def truth_columns(reference: str, axes: tuple[str, ...], timing: str = "band", drives=(), level: str = "none") -> Columns:
    """Target and truth columns for ``reference``, ``axes`` and ``timing`` (``band`` | ``instant``),
    taking the best truth EVERY drive of the call has (module docstring): band-limited if asked
    for and present, else instantaneous, else (a recording) the reference itself."""
    if timing not in TIMINGS:
        raise BadInput(f"timing {timing!r} is not one of {', '.join(TIMINGS)}", field="--timing")
    target, truth = reference_columns(reference, axes, level)
    named = [(drive_name(d, i), d) for i, d in enumerate(drives)]
    if reference == "pose":
        # a real drive's own reference: trained on it and scored against it, in its band
        band, note = reference_band([d for _, d in named]) if named else (None, None)
        return Columns(tuple(target), tuple(target), timing, note, reference=reference, band_hz=band)
    note = None
    if timing == "band":
        band = [f"{BAND[column_prefix(c)]}_{c[-1]}" for c in truth]
        lacking = next(((w, c) for w, d in named for c in band if c not in d), None)
        if lacking is None:
            target = band if target == truth else target
            truth = band
        else:
            note = (f"{lacking[0]} has no band-limited truth (column {lacking[1]!r}): scored against the "
                    f"instantaneous truth {column_prefix(truth[0])} instead")
    lacking = next(((w, c) for w, d in named for c in truth if c not in d), None)
    pose = [f"{F_REF}_{a}" for a in axes]
    if lacking is not None and named and all(c in d for _, d in named for c in pose):
        # a real drive: no truth, but the fused pose's specific force, which every reference is scored against
        band, note = reference_band([d for _, d in named])
        return Columns(tuple(target), tuple(pose), timing, note, reference=reference, band_hz=band)
    if lacking is not None:
        note = (f"{lacking[0]} has no truth (column {lacking[1]!r}, a recording): scored against the "
                f"reference {column_prefix(target[0])} itself")
        return Columns(tuple(target), tuple(target), timing, note, has_truth=False, reference=reference)
    return Columns(tuple(target), tuple(truth), timing, note)


def reference_band(drives) -> tuple[tuple[float, float], str | None]:
    """The band ``f_ref`` is good for, common to ``drives`` (the narrowest: the highest low edge, the lowest
    high edge), from each drive's ``meta["references"]["f_ref"]["band_hz"]``; a drive whose meta lacks it is
    taken at :data:`DEFAULT_F_REF_BAND`, which the note says. BadInput naming the drive for a malformed band."""
    lo, hi, note = 0.0, float("inf"), None
    for i, d in enumerate(drives):
        band = _listed_band(d.meta or {})
        if band is None:
            band = DEFAULT_F_REF_BAND
            note = note or (f"{drive_name(d, i)}: meta lacks references.f_ref.band_hz; f_ref taken as good in "
                            f"[{DEFAULT_F_REF_BAND[0]:g}, {DEFAULT_F_REF_BAND[1]:g}] Hz")
        try:
            b_lo, b_hi = (float(v) for v in band)
        except (TypeError, ValueError):
            raise BadInput(f"references.f_ref.band_hz {band!r} is not [lo, hi] in Hz", source=drive_name(d, i),
                           field="meta references.f_ref.band_hz") from None
        if not (0 <= b_lo < b_hi):
            raise BadInput(f"references.f_ref.band_hz {band!r} must be 0 <= lo < hi (Hz)", source=drive_name(d, i),
                           field="meta references.f_ref.band_hz")
        lo, hi = max(lo, b_lo), min(hi, b_hi)
    if not lo < hi:
        raise BadInput(f"the drives' f_ref bands do not overlap ([{lo:g}, {hi:g}] Hz)", source=drive_name(drives[0], 0),
                       field="meta references.f_ref.band_hz")
    return (lo, hi), note


def _listed_band(meta) -> object:
    """``band_hz`` of the f_ref entry of ``meta["references"]``: the keyed form ``{"f_ref": {...}}`` or a
    list of ``{name, columns, band_hz}`` (the entry whose columns are ``f_ref_*``); None where absent."""
    listed = meta.get("references")
    if isinstance(listed, dict):
        ref = listed.get(F_REF)
        return ref.get("band_hz") if isinstance(ref, dict) else None
    if isinstance(listed, (list, tuple)):
        for ref in listed:
            cols = ref.get("columns") if isinstance(ref, dict) else None
            if isinstance(cols, (list, tuple)) and any(str(c).startswith(f"{F_REF}_") for c in cols):
                return ref.get("band_hz")
    return None


def blocks(n: int, fractions=DEFAULT_FRACTIONS) -> tuple[slice, slice, slice]:
    """Contiguous chronological (train, validation, test) slices of ``n`` rows."""
    f_tr, f_va, f_te = fractions
    if min(fractions) < 0 or abs(f_tr + f_va + f_te - 1.0) > 1e-9 or f_tr <= 0:
        raise ValueError(f"fractions {fractions} must be >= 0, sum to 1, train > 0")
    a = int(round(n * f_tr))
    b = a + int(round(n * f_va)) if f_te > 0 else n
    return slice(0, a), slice(a, b), slice(b, n)


@dataclass
class Part:
    """One block of one drive: raw features, target, truth and raw axes (rows aligned)."""

    X: np.ndarray          # (n, n_inputs) raw features
    T: np.ndarray          # (n, n_out) training reference
    E: np.ndarray          # (n, n_out) truth to evaluate against
    raw: np.ndarray        # (n, n_out) raw accelerometer of the calibrated axes
    t: np.ndarray          # (n,) time
    drive: int             # index into the drive list
    rows: slice | np.ndarray   # rows of that drive (a slice, or their indices where some are left out)


def check_columns(drive, columns, *, where: str) -> None:
    """Every column present and finite; BadInput naming the drive, column and row otherwise."""
    for c in columns:
        if c not in drive:
            have = ", ".join(drive.columns)
            hint = (": derive it from the encoder counts with `accelcal import FILE --encoder radius=R,ppr=N`"
                    if c == "a_enc" and "enc_counts" in drive else "")
            raise BadInput(f"column {c!r} is missing (has: {have}){hint}", source=where, field=f"column {c!r}")
        v = np.asarray(drive.columns[c])
        if not np.issubdtype(v.dtype, np.number):
            raise BadInput(f"column {c!r} is not numeric ({v.dtype})", source=where, field=f"column {c!r}")
        bad = ~np.isfinite(v.astype(np.float64))
        if bad.any():
            i = int(np.argmax(bad))
            raise BadInput(f"column {c!r} has a non-finite value {float(v[i])!r} at row {i}", source=where,
                           field=f"column {c!r}")


def drive_name(drive, i: int) -> str:
    return str(drive.path) if getattr(drive, "path", None) else f"drive[{i}]"


def make_parts(drive, i: int, spec, columns: Columns, axes: tuple[str, ...], fractions,
               *, skip_warmup: bool = True, ends_s: float = 0.0, split=None) -> tuple[Part, Part, Part]:
    """Features and targets of one drive, cut into (train, val, test) parts; ``columns`` from
    :func:`truth_columns` for the call's drives. ``ends_s`` > 0 with the encoder as the target leaves
    the first and last ``ends_s`` seconds out of the training and validation parts
    (:func:`encoder_ends`). ``split``: explicit (train, val, test) row indices in place of the
    chronological ``fractions`` (a cross-validation fold, :mod:`accelcal.calib.folds`); the first
    ``spec.max_delay`` rows, whose delayed inputs are padding, are left out of all three."""
    where = drive_name(drive, i)
    raw_cols = [f"a_raw_{a}" for a in axes]
    check_columns(drive, ["t", *columns.target, *columns.truth, *raw_cols, *spec.required_columns(drive)], where=where)
    X = spec.matrix(drive)
    T = np.stack([np.asarray(drive[c], dtype=np.float64) for c in columns.target], axis=1)
    E = np.stack([np.asarray(drive[c], dtype=np.float64) for c in columns.truth], axis=1)
    R = np.stack([np.asarray(drive[c], dtype=np.float64) for c in raw_cols], axis=1)
    t = np.asarray(drive["t"], dtype=np.float64)
    usable = usable_for(drive, spec, axes)
    ends = encoder_ends(drive, columns, ends_s)
    out = []
    cuts = blocks(drive.n, fractions) if split is None else [np.asarray(r, dtype=np.int64) for r in split]
    for k, sl in enumerate(cuts):
        if not isinstance(sl, slice):
            sl = sl[sl >= spec.max_delay]
            keep = usable if ends is None or k == 2 else (ends if usable is None else usable & ends)
            sl = sl if keep is None else sl[keep[sl]]
            out.append(Part(X[sl], T[sl], E[sl], R[sl], t[sl], i, sl))
            continue
        if k == 0 and skip_warmup and spec.max_delay:
            # the first rows have padded (not real) delayed inputs: do not train on them
            sl = slice(min(sl.start + spec.max_delay, sl.stop), sl.stop)
        keep = usable
        if ends is not None and k < 2:
            keep = ends if keep is None else keep & ends
        if keep is not None:
            # rows whose delayed inputs span a gap, or whose raw axes sit at their rail, are left out
            sl = sl.start + np.flatnonzero(keep[sl])
        out.append(Part(X[sl], T[sl], E[sl], R[sl], t[sl], i, sl))
    return tuple(out)


#: seconds at each end of a training drive left out when the encoder is the reference (:func:`encoder_ends`):
#: the span the simulator's drive metadata reports the encoder's error over apart
#: (``accelcal.sim.sensor.encoder.ENDS_S``; the calibration layer does not import the simulator)
ENCODER_ENDS_S = 1.0


def encoder_ends(drive, columns: Columns, ends_s: float) -> np.ndarray | None:
    """The rows outside the first and last ``ends_s`` seconds of ``drive`` (boolean), None when nothing
    is left out (``ends_s`` 0, or a target other than the encoder's ``a_enc``).

    The encoder's acceleration is a smoothing second derivative of its counts: over the first and
    last half window it is a polynomial evaluated off its centre (:mod:`accelcal.sim.sensor.encoder`),
    and a drive that starts in a manoeuvre is off by metres per second squared there (a merge drive:
    -6.2 m/s^2 at t = 0.02 s, 1.27 m/s^2 RMS over the first 3 s against 0.04-0.06 later); a logger's
    start-up and shutdown are no better. ``ENDS_S`` (1 s) is the span the drive metadata reports the
    encoder's error over apart (:data:`ENCODER_ENDS_S`)."""
    if not ends_s or not {"a_enc", LEVEL_COLUMN} & set(columns.target):
        return None
    t = np.asarray(drive["t"], dtype=np.float64)
    return (t >= t[0] + ends_s) & (t <= t[-1] - ends_s)


def usable_rows(drive, max_delay: int, columns=("a_raw_x", "a_raw_y", "a_raw_z")) -> np.ndarray | None:
    """None when every row is usable, else the boolean mask of :func:`accelcal.core.quality.usable_rows`:
    no gap among a row's delayed inputs, none of the raw ``columns`` clipped at its rail (the part's
    range from a simulated drive's sensor spec, else the channel's own largest |value|)."""
    chans = [c for c in dict.fromkeys(columns) if c.startswith("a_raw_")]
    ok = _usable(drive.columns, max_delay, chans, rail=_rail(drive))
    return None if ok.all() else ok


def _rail(drive) -> float | None:
    """The simulated part's range in m/s^2 (its output is clipped there; inf for a part simulated without
    saturation), None for a recording: from the spec's ``output`` table (the datasheet, not the unit)."""
    sensor = drive.record.sensor
    out = None if sensor is None else sensor.section("output")
    g = None if out is None else out.get("range_g")
    if isinstance(g, bool) or not isinstance(g, (int, float)):
        return None
    return float(g) * G0 if out.get("saturation", True) else float("inf")


def usable_for(drive, spec, axes) -> np.ndarray | None:
    """:func:`usable_rows` for a calibration on ``spec``'s inputs (a FeatureSpec) of ``axes``: the raw
    axes it reads and the ones it calibrates, its delayed inputs' depth. The one mask ``make_parts``,
    the reported count and ``apply`` share."""
    return usable_rows(drive, spec.max_delay, [*spec.required_columns(drive), *(f"a_raw_{a}" for a in axes)])


def masked_rows(drive, spec, axes) -> int:
    """How many rows of ``drive`` :func:`usable_for` leaves out."""
    ok = usable_for(drive, spec, axes)
    return 0 if ok is None else int((~ok).sum())


def concat(parts: list[Part]) -> dict[str, np.ndarray]:
    keep = [p for p in parts if len(p.t)]
    if not keep:
        return {"X": np.zeros((0, 0)), "T": np.zeros((0, 0)), "E": np.zeros((0, 0)), "raw": np.zeros((0, 0)),
                "t": np.zeros(0)}
    return {k: np.concatenate([getattr(p, k) for p in keep], axis=0) for k in ("X", "T", "E", "raw", "t")}


#: Relative difference of two sample rates above which a model and data do not belong together
#: (the delayed inputs a_o(k-1), the noise level and the sensor's filter all depend on the rate;
#: 1e-3 is well above the jitter of a recording's mean rate and well below any ODR step).
RATE_RTOL = 1e-3


def sample_rate(drive) -> float | None:
    """The output data rate (Hz): the drive's meta ``odr_hz`` where present, else 1 / the median
    step of its time column ``t``; None with fewer than two rows or no time column."""
    odr = drive.record.odr_hz           # checked positive and finite when the record was built
    if odr is not None:
        return odr
    if "t" not in drive:
        return None
    t = np.asarray(drive["t"], dtype=np.float64)
    if len(t) < 2:
        return None
    step = float(np.median(np.diff(t)))
    return 1.0 / step if step > 0 else None


def rates_differ(a: float, b: float) -> bool:
    return abs(a - b) > RATE_RTOL * max(abs(a), abs(b))


def unit_of(drive) -> tuple[str, int] | None:
    """The sensor unit a drive was recorded with: (sensor name, unit seed) from its record
    (:attr:`accelcal.core.record.DriveRecord.unit`); None for a recording that does not say."""
    return drive.record.unit
