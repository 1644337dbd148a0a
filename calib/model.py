"""A trained calibration: weights + normalization + feature spec + training record.

Saved as one ``.npz`` file (``numpy.savez``, read back with
``allow_pickle=False``): numeric arrays for the weights and the normalization,
and one JSON document (``meta``) for everything else. Loading never executes
code from the file; every field is validated before it is trusted.

Optional parts (files written before them load without them): ``extension`` (array ``ext_L``,
(n_out, n_in): a plain network's linear continuation beyond the training envelope,
:mod:`accelcal.calib.envelope`), ``unc_cov`` / ``unc_sigma`` (the predictive uncertainty,
:mod:`accelcal.calib.uncertainty`) and ``sample_rate_hz`` in the metadata (the training drives'
output rate; :meth:`CalibrationModel.predict` refuses data of another rate) and ``offset_only`` (axes
the training truth did not excite, calibrated by their offset alone: ``accelcal.calib.api.calibrate``).
"""
from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from accelcal.core.atomic import atomic_path
from accelcal.core.errors import BadInput, require_file
from accelcal.core.version import __version__
from accelcal.core.vocab import AXES, TIMINGS

from accelcal.calib.features import FeatureSpec, MinMax, resolve
from accelcal.calib.kinds import KINDS as _KINDS, Kind
from accelcal.calib.protocol import drive_name, rates_differ, sample_rate, unit_of

FORMAT = "accelcal-model"
FORMAT_VERSION = 1
#: the kinds a file may name when this module is imported (the live table: :data:`accelcal.calib.kinds.KINDS`)
KINDS = tuple(_KINDS)


@dataclass
class CalibrationModel:
    """``kind`` names the map that reads these fields (:mod:`accelcal.calib.kinds`): ``mlp`` (a
    trained network), ``linear`` (bias + scale + misalignment) or ``none`` (the raw output, for
    comparison); what differs between them is asked of :attr:`map`."""

    kind: str
    trainer: str
    axes: tuple[str, ...]
    feature_spec: dict
    reference: str
    sizes: tuple[int, ...] = ()
    skip: bool = False
    clamp: bool = False
    params: np.ndarray = field(default_factory=lambda: np.zeros(0))
    x_norm: MinMax | None = None
    y_norm: MinMax | None = None
    coef: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    record: list[dict] = field(default_factory=list)
    stop_reason: str | None = None
    iterations: int = 0
    best_iteration: int = 0
    info: dict = field(default_factory=dict)
    version: str = __version__
    extension: np.ndarray | None = None      # (n_out, n_in) normalized slope beyond the envelope
    unc_cov: np.ndarray | None = None        # (P, P) for mlp, (n_out, 4, 4) for linear
    unc_sigma: np.ndarray | None = None      # (n_out,) residual std (normalized for mlp, m/s^2 for linear)
    sample_rate_hz: float | None = None      # the training drives' output rate
    offset_only: dict | None = None          # {axis: offset m/s^2}: axes the training truth did not excite
    #: {axis: [slope m/s^2/degC, reference degC]}: the temperature term of an offset-only axis of a model
    #: that reads the temperature (its bias drift is identified where its scale is not)
    offset_temp: dict | None = None

    @property
    def map(self) -> Kind:
        """The kind of map (:mod:`accelcal.calib.kinds`) that reads this model's fields."""
        return _KINDS[self.kind]

    @property
    def calibrates(self) -> bool:
        """Something was fitted (False: the raw output itself, :attr:`accelcal.calib.kinds.Kind.calibrates`)."""
        return self.map.calibrates

    @property
    def is_network(self) -> bool:
        return self.map.is_network

    @property
    def has_envelope(self) -> bool:
        return self.map.has_envelope

    @property
    def spec(self) -> FeatureSpec:
        return FeatureSpec.from_dict(self.feature_spec)

    @property
    def timing(self) -> str:
        """The truth timing it was trained on (``accelcal.calib.protocol.TIMINGS``, stamped by
        ``calibrate`` in ``info["truth"]``); a model from before the band-limited truth existed
        was trained on the instantaneous one."""
        t = (self.info.get("truth") or {}).get("timing")
        return t if t in TIMINGS else "instant"

    @property
    def units(self) -> list[tuple[str, int]] | None:
        """The sensor units it was trained on, (sensor name, unit seed) (``info["units"]``, which
        ``accelcal calibrate --save`` stamps; [] for recordings that do not say); None for a file
        without the stamp (saved before issue 40, or by the API), whose unit cannot be checked."""
        units = self.info.get("units")
        return None if units is None else [(str(n), int(s)) for n, s in units]

    def check_unit(self, drive, allow_other_unit: bool = False) -> None:
        """BadInput naming the data file and both units when ``drive`` is of another unit than the
        training drives (a calibration is of one unit), unless allowed; recordings that do not say
        their unit, and models that do not record theirs (:attr:`units` None or []), are not checked."""
        have, unit = self.units, unit_of(drive)
        if allow_other_unit or not have or unit is None or unit in have:
            return
        trained = ", ".join(f"{n} unit {u}" for n, u in have)
        raise BadInput(f"the data is from {unit[0]} unit {unit[1]}, the model was trained on {trained}: a calibration "
                       "is of one unit (pass --allow-other-unit to apply it anyway)", source=drive_name(drive, 0))

    # -- prediction ----------------------------------------------------------
    def check_rate(self, drive) -> None:
        """BadInput naming the data file when its sample rate is not the training drives'."""
        if self.sample_rate_hz is None or not self.calibrates:
            return
        rate = sample_rate(drive)
        if rate is not None and rates_differ(rate, self.sample_rate_hz):
            raise BadInput(f"sample rate {rate:.6g} Hz differs from the {self.sample_rate_hz:.6g} Hz the model was "
                           "trained at (its delayed inputs and noise level are per sample): resample the data or "
                           "train on drives of this rate", source=drive_name(drive, 0), field="t (sample rate)")

    def inputs(self, drive) -> np.ndarray:
        """The model's raw inputs for every row of ``drive``: the calibrated raw axes (``none``),
        the three raw axes (``linear``) or the feature matrix (``mlp``); columns checked."""
        self.check_rate(drive)
        return self.map.inputs(self, drive)

    def predict(self, drive) -> np.ndarray:
        """Calibrated acceleration (n, len(axes)) for every row of ``drive``."""
        return self.predict_inputs(self.inputs(drive))

    def predict_inputs(self, X: np.ndarray) -> np.ndarray:
        y = self.map.predict(self, X)
        if not self.calibrates:
            return y
        temp = self._temp_column()
        for k, col, offset in self._offset_only_columns():
            # the training truth did not move on this axis: its scale and cross-axis terms are not
            # identified, only its offset; anything fitted there is a constant (measured: highway
            # consumer unit 3, y trained on a drive without a lane change, LM 6.3x the raw error on
            # the next drive), so the output is the raw axis less that offset, and less its
            # temperature drift where the model reads the temperature (offset_temp)
            y[:, k] = X[:, col] - offset
            term = (self.offset_temp or {}).get(self.axes[k])
            if term is not None and temp is not None:
                y[:, k] -= term[0] * (X[:, temp] - term[1])
        return y

    def _temp_column(self) -> int | None:
        """The input column of the temperature reading (a map that reads it), else None."""
        if not self.offset_temp:
            return None
        cols = self.map.input_names(self)
        return cols.index("temp") if "temp" in cols else None

    def shift_output(self, delta) -> None:
        """Add ``delta`` (n_out,) m/s^2 to every output: the map's constant term (a network's output
        bias b_L in normalized units, a linear calibration's d); used to move the constant to the
        equal-weight gauge of the per-drive offsets (:mod:`accelcal.calib.drive_offsets`)."""
        self.map.shift_output(self, np.asarray(delta, dtype=np.float64))

    def _offset_only_columns(self) -> list[tuple[int, int, float]]:
        """(output index, input column of a_raw_<axis>(k), offset) per offset-only axis."""
        if not self.offset_only:
            return []
        # a linear model's inputs are the three raw axes; a network's its feature columns
        names = self.map.input_names(self)
        out = []
        for a, offset in sorted(self.offset_only.items()):
            col = self.map.raw_input(a)
            if col not in names:
                raise ValueError(f"offset-only axis {a!r} needs input {col!r}, which the model does not have")
            out.append((self.axes.index(a), names.index(col), float(offset)))
        return out

    def predict_with_std(self, drive) -> tuple[np.ndarray, np.ndarray | None]:
        """(prediction, per-sample predictive std) (n, len(axes)) in m/s^2; the std is None for a
        model without uncertainty (``none``, files written before it)."""
        X = self.inputs(drive)
        return self.predict_inputs(X), self.std_inputs(X)

    def std_inputs(self, X: np.ndarray) -> np.ndarray | None:
        """Predictive std for the raw inputs ``X`` of :meth:`inputs` (:mod:`accelcal.calib.uncertainty`)."""
        if self.unc_cov is None or self.unc_sigma is None:
            return None
        std = self.map.std(self, X)
        for k, _, _ in self._offset_only_columns():
            std[:, k] = np.nan    # the unidentified scale error is unknown: no band is honest there
        return std

    def envelope(self, drive) -> dict | None:
        """Share of ``drive``'s rows outside the training envelope (:func:`accelcal.calib.envelope.summary`);
        None for models without one (``none``, ``linear``)."""
        if not self.has_envelope:
            return None
        return self.envelope_inputs(self.inputs(drive))

    def envelope_inputs(self, X: np.ndarray) -> dict | None:
        return self.map.envelope(self, X) if self.has_envelope else None

    def predict_features(self, X: np.ndarray) -> np.ndarray:
        """The map's own output for raw (un-normalized) input rows ``X`` (a network's for feature rows),
        without the offset-only axes of :meth:`predict_inputs`."""
        return self.map.predict(self, X)

    # -- persistence -----------------------------------------------------------
    def meta(self) -> dict:
        return {"format": FORMAT, "format_version": FORMAT_VERSION, "software_version": self.version,
                "kind": self.kind, "trainer": self.trainer, "axes": list(self.axes),
                "feature_spec": self.feature_spec, "reference": self.reference, "sizes": list(self.sizes), "skip": bool(self.skip),
                "clamp": bool(self.clamp),
                "record": self.record, "stop_reason": self.stop_reason, "iterations": int(self.iterations),
                "best_iteration": int(self.best_iteration), "info": self.info,
                "sample_rate_hz": None if self.sample_rate_hz is None else float(self.sample_rate_hz),
                "offset_only": self.offset_only or None,
                **({"offset_temp": self.offset_temp} if self.offset_temp else {})}

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically; the same model gives the same bytes."""
        path = Path(path)
        arrays = {"params": np.asarray(self.params, dtype=np.float64),
                  "coef": np.asarray(self.coef, dtype=np.float64).reshape(-1, 4)}
        for name, nm in (("x", self.x_norm), ("y", self.y_norm)):
            arrays[f"{name}_lo"] = np.zeros(0) if nm is None else nm.lo
            arrays[f"{name}_hi"] = np.zeros(0) if nm is None else nm.hi
        for name, v in (("ext_L", self.extension), ("unc_cov", self.unc_cov), ("unc_sigma", self.unc_sigma)):
            if v is not None:
                arrays[name] = np.asarray(v, dtype=np.float64)
        arrays["meta"] = np.array(json.dumps(self.meta(), sort_keys=True, allow_nan=False,
                                             default=lambda o: o.item() if hasattr(o, "item") else str(o)))
        buf = io.BytesIO()
        # np.savez stamps the current time into the zip; a fixed date keeps the bytes reproducible.
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_STORED) as zf:
            for name in sorted(arrays):
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                with zf.open(info, "w", force_zip64=True) as fh:
                    np.lib.format.write_array(fh, np.asanyarray(arrays[name]), allow_pickle=False)
        with atomic_path(path) as tmp:
            tmp.write_bytes(buf.getvalue())
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, *, features: str | None = None,
             axes: tuple[str, ...] | None = None) -> "CalibrationModel":
        """Read and validate a model file. ``features``/``axes``, when given, must match the
        model's (a model trained on another feature set or other axes is a BadInput)."""
        path = Path(path)
        where = require_file(path, "a .npz model file")
        with open(path, "rb") as fh:
            head = fh.read(4)
        if head != b"PK\x03\x04":   # np.load would try the file as a pickle and say so, misleadingly
            raise BadInput(f"not a readable model file: not an .npz (zip) archive, it starts with {head!r} "
                           "(`accelcal calibrate --save MODEL.npz` writes one)", source=where)
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        except Exception as exc:
            raise BadInput(f"not a readable model file ({type(exc).__name__}: {str(exc).splitlines()[0]})",
                           source=where) from None
        need = ("meta", "params", "coef", "x_lo", "x_hi", "y_lo", "y_hi")
        missing = [k for k in need if k not in arrays]
        if missing:
            raise BadInput(f"model file lacks array {missing[0]!r}", source=where)
        try:
            meta = json.loads(str(arrays["meta"][()]))
        except ValueError as exc:
            raise BadInput(f"model metadata is not valid JSON ({exc})", source=where) from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise BadInput(f"'format' is {meta.get('format') if isinstance(meta, dict) else None!r}, "
                           f"expected {FORMAT!r}", source=where)
        if meta.get("format_version") != FORMAT_VERSION:
            raise BadInput(f"'format_version' is {meta.get('format_version')!r}, expected {FORMAT_VERSION}",
                           source=where)
        kind = meta.get("kind")
        if not isinstance(kind, str) or kind not in _KINDS:
            raise BadInput(f"'kind' is {kind!r}, expected one of {tuple(_KINDS)}", source=where)
        m_axes = tuple(meta.get("axes") or ())
        if not m_axes or any(a not in AXES for a in m_axes):
            raise BadInput(f"'axes' is {meta.get('axes')!r}", source=where)
        spec = FeatureSpec.from_dict(meta.get("feature_spec") or {})
        model = cls(kind=kind, trainer=str(meta.get("trainer")), axes=m_axes, feature_spec=spec.to_dict(),
                    reference=str(meta.get("reference")), sizes=tuple(int(s) for s in meta.get("sizes") or ()),
                    skip=bool(meta.get("skip", False)), clamp=bool(meta.get("clamp", False)),
                    params=arrays["params"].astype(np.float64), coef=arrays["coef"].astype(np.float64),
                    record=list(meta.get("record") or []), stop_reason=meta.get("stop_reason"),
                    iterations=int(meta.get("iterations") or 0), best_iteration=int(meta.get("best_iteration") or 0),
                    info=dict(meta.get("info") or {}), version=str(meta.get("software_version")))
        rate = meta.get("sample_rate_hz")
        if rate is not None:
            if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not np.isfinite(rate) or rate <= 0:
                raise BadInput(f"'sample_rate_hz' is {rate!r}, expected a positive number", source=where)
            model.sample_rate_hz = float(rate)
        units = model.info.get("units")
        if units is not None and not (isinstance(units, list) and all(
                isinstance(u, list) and len(u) == 2 and isinstance(u[0], str) and isinstance(u[1], int)
                and not isinstance(u[1], bool) for u in units)):
            raise BadInput(f"'info.units' is {units!r}, expected a list of [sensor name, unit seed]", source=where)
        model.offset_only = _offset_only(meta.get("offset_only"), m_axes, where)
        model.offset_temp = _offset_temp(meta.get("offset_temp"), model.offset_only, where)
        model.map.check_loaded(model, arrays, where)
        if features is not None:
            want = resolve(features, m_axes, spec.noise_seed)
            if want.to_dict() != spec.to_dict():
                raise BadInput(f"model was trained on feature set {spec.name!r} ({', '.join(spec.columns)}), "
                               f"not {features!r}", source=where, field="--features")
        if axes is not None and tuple(axes) != m_axes:
            raise BadInput(f"model calibrates axes {''.join(m_axes)!r}, not {''.join(axes)!r}",
                           source=where, field="--axes")
        return model


def _offset_only(value, axes: tuple[str, ...], where: str) -> dict | None:
    """The validated ``offset_only`` metadata: {calibrated axis: finite offset in m/s^2}, or None."""
    if value is None:
        return None
    if not isinstance(value, dict) or any(a not in axes for a in value) or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) for v in value.values()):
        raise BadInput(f"'offset_only' is {value!r}, expected {{axis: offset}} for axes of {''.join(axes)!r}",
                       source=where)
    return {str(a): float(v) for a, v in value.items()} or None


def _offset_temp(value, offset_only: dict | None, where: str) -> dict | None:
    """The validated ``offset_temp`` metadata: {offset-only axis: [finite slope, finite reference]}, or None."""
    if value is None:
        return None
    ok = isinstance(value, dict) and all(
        a in (offset_only or {}) and isinstance(v, list) and len(v) == 2
        and all(not isinstance(x, bool) and isinstance(x, (int, float)) and np.isfinite(x) for x in v)
        for a, v in value.items())
    if not ok:
        raise BadInput(f"'offset_temp' is {value!r}, expected {{offset-only axis: [slope, reference]}}", source=where)
    return {str(a): [float(v[0]), float(v[1])] for a, v in value.items()} or None
