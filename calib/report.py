"""What one ``calibrate`` call reports: :class:`CalibrationReport` (rows per trainer and axis,
the trained models, the test signals), its table and headline, and the headline ratio
:func:`floor_ratio` (``rmse / floor_filtered``; the keys of a row are described in
:mod:`accelcal.calib.api`). :data:`Floor` is the type of the floor hook the evaluation layer
injects (the simulated unit's true parameters, which the calibrator never sees).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from accelcal.calib.model import CalibrationModel
from accelcal.calib.plots import plot_report

#: ``floor(test_drives, rows, truth_columns, train=training_drives) -> {"floor_static": [...],
#: "floor_filtered": [...], "floor_blind": [...] | None, ...} | None``: per truth column, the RMSE of
#: what knowledge no calibrator has (the simulated unit's true parameters; for ``floor_blind``
#: without the test drive's own turn-on bias) achieves against that truth on those rows; other keys
#: go to ``info["floor"]``.
Floor = Callable[..., "Mapping[str, Any] | None"]
FLOOR_KEYS = ("floor_static", "floor_filtered")
#: floors a hook may leave out (None): ``floor_blind`` needs training drives of the same unit
OPTIONAL_FLOOR_KEYS = ("floor_blind",)


@dataclass
class CalibrationReport:
    """Rows (one per trainer and axis), the trained models, and the test-set signals."""

    rows: list[dict]
    models: dict[str, CalibrationModel]
    axes: tuple[str, ...]
    reference: str
    feature_spec: dict
    test: dict = field(default_factory=dict)      # t, truth, raw, reference, predictions{trainer: (n, n_out)}
    info: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The ``calibrate --json`` shape: ``{"results": [...], ...}``."""
        return {"results": self.rows, "reference": self.reference, "axes": "".join(self.axes),
                "features": self.feature_spec, "info": self.info}

    def row(self, trainer: str, axis: str) -> dict:
        for r in self.rows:
            if r["trainer"] == trainer and r["axis"] == axis:
                return r
        raise KeyError((trainer, axis))

    def headline(self) -> dict:
        """Per trainer, the means over its EXCITED axes (rows with ``unexcited`` true left out):
        ``{trainer: {"rmse_mean", "raw_rmse_mean", "rmse_over_floor_mean" (mean of rmse /
        floor_filtered over the excited axes that have a floor; None without), "coverage_2sigma_mean"
        (None without uncertainty), "out_of_envelope_pct", "axes" (the excited axes, a string),
        "unexcited" (the left-out axes, a string)}}``; the means are None when no axis is excited."""
        out: dict[str, dict] = {}
        for name in dict.fromkeys(r["trainer"] for r in self.rows):
            rows = [r for r in self.rows if r["trainer"] == name]
            keep = [r for r in rows if not r.get("unexcited")]

            def mean(vals):
                vals = [float(v) for v in vals if v is not None]
                return float(np.mean(vals)) if vals else None

            out[name] = {"rmse_mean": mean(r["rmse"] for r in keep),
                         "raw_rmse_mean": mean(r["raw_rmse"] for r in keep),
                         "rmse_over_floor_mean": mean(floor_ratio(r) for r in keep),
                         "rmse_over_protocol_floor_mean": mean(protocol_ratio(r) for r in keep),
                         "coverage_2sigma_mean": mean(r.get("coverage_2sigma") for r in keep),
                         "out_of_envelope_pct": rows[0].get("out_of_envelope_pct"),
                         "axes": "".join(r["axis"] for r in keep),
                         "unexcited": "".join(r["axis"] for r in rows if r.get("unexcited"))}
        return out

    def table(self) -> str:
        """Plain-text comparison table: per trainer and axis the RMSE, the raw RMSE, both floors
        and RMSE / floor_filtered, under a header naming the truth scored against; then the test
        truth's RMS, the noise it is compared with, % of test rows out of the training envelope,
        the mean predicted sigma and the +/- 2 sigma coverage; ``UNEXCITED`` ends the line of an
        axis whose truth moves less than the noise."""
        head = f"{'trainer':<8} {'axis':<4} {'rmse':>9} {'raw':>9} {'floor_st':>9} {'floor_fi':>9} " \
               f"{'floor_bl':>9} {'rmse/ff':>8} {'rmse/fp':>8} {'reduct%':>8} {'max':>8} {'iters':>6} {'sec':>7} {'truth_rms':>9} " \
               f"{'noise':>8} {'out_env%':>8} {'sigma':>8} {'cov2s':>6}  stop"
        truth = f"scored against: {self.info.get('scored_against')} ({', '.join(self.info.get('truth_columns', []))})"
        band = self.info.get("band_hz")
        if band:
            truth += (f" in [{band[0]:g}, {'inf' if band[1] is None else format(band[1], 'g')}] Hz: output, raw and "
                      f"reference through the same filter ({self.info.get('band_filter')})")
        if self.info.get("fit_band_hz"):
            fb = self.info["fit_band_hz"]
            truth += f"; fitted in [{fb[0]:g}, {fb[1]:g}] Hz (regressor and target band-limited before the fit)"
        lines = [f"reference: {self.reference}   features: {self.feature_spec.get('name')}   "
                 f"train/val/test rows: {self.info.get('n_train')}/{self.info.get('n_val')}/"
                 f"{self.info.get('n_test')}  (m/s^2)", truth]
        if self.info.get("truth_note"):
            lines.append(f"note: {self.info['truth_note']}")
        if any(r.get("unexcited") for r in self.rows):
            lines.append("UNEXCITED: the test truth's RMS about its mean is below the noise (truth_rms < noise); "
                         "such axes are left out of headline means")
        if self.info.get("train_unexcited"):
            lines.append(f"OFFSET ONLY on {self.info['train_unexcited']}: the TRAINING target did not move there, "
                         "so only the offset is calibrated (train on a drive that excites it)")
        if self.info.get("masked_rows"):
            left = ", ".join(f"{k}: {v}" for k, v in self.info["masked_rows"].items())
            lines.append(f"LEFT OUT rows whose delayed inputs span a gap in t or whose raw axes sit at their rail "
                         f"(clipped): {left}")
        att = self.info.get("attitude")
        if att:
            parts = []
            for name, a in att.items():
                sc = ", ".join(f"{ax} {v:.3f}" for ax, v in a["apparent_scale"].items() if v is not None)
                pg, rg = a.get("pitch_gradient_deg_per_g"), a.get("roll_gradient_deg_per_g")
                grads = ", ".join(x for x in ((f"pitch {pg:.2f} deg/g" if pg is not None else ""),
                                               (f"roll {rg:.2f} deg/g" if rg is not None else "")) if x)
                if sc:
                    parts.append(f"{name}: f = {sc} x a_kin ({grads})" if grads else f"{name}: f = {sc} x a_kin")
            if parts:
                lines.append("ATTITUDE: against this reference a fitted scale also holds gravity through the car's "
                             "pitch and roll, not the sensor's: " + "; ".join(parts))
        lv = self.info.get("level")
        if lv:
            each = ", ".join(f"{x['drive']}: {x['pitch_rms_deg']:.2f} deg, {x['correction_rms']:.3f} m/s^2"
                             for x in lv["train"])
            lines.append(f"LEVELLED the encoder by the gyro's pitch (tau {lv['tau_s']:g} s; RMS pitch and correction "
                         f"per training drive: {each}): trained on a specific force, scored against f")
        ends = self.info.get("encoder_ends")
        if ends:
            n = sum(ends["rows"].values())
            lines.append(f"LEFT OUT the first and last {ends['seconds']:g} s of each training drive ({n} rows): the "
                         "encoder's acceleration is off at a drive's ends (--encoder-ends 0 keeps them)")
        if any(r.get("same_drive") for r in self.rows):
            lines.append("SAME DRIVE: the test drive is a training drive (--allow-same-drive): these are rows the fit "
                         "has seen, not a new drive")
        out = [r for r in self.rows if r.get("rmse_out_of_envelope") is not None and r.get("rmse_in_envelope") is not None]
        if out:
            lines.append("OUT OF ENVELOPE (test rows with an input beyond the training range; rmse there / inside): " +
                         ", ".join(f"{r['trainer']} {r['axis']} {r['out_of_envelope_pct']:.0f} % "
                                   f"{r['rmse_out_of_envelope']:.3g} / {r['rmse_in_envelope']:.3g}" for r in out))
        if any(r.get("beats_floor") for r in self.rows):
            lines.append("BEATS-FLOOR: below floor_fi, which the unit's true parameters and the best linear filter "
                         "reach: the calibrator learned the drive's signal (its few acceleration levels), not the "
                         "sensor; test on a drive that excites more")
        linear = sorted({r["trainer"] for r in self.rows if r.get("model_kept") == "linear part"})
        if linear:
            lines.append(f"LINEAR-PART ({', '.join(linear)}): the residual network did not beat its own linear part "
                         "on the validation rows (calib/linear_part.py), so the model is that linear part (the fir closed form on "
                         "the same inputs): its rows are fir's, not a second method's")
        if any(r.get("raw_beats_floor_blind") for r in self.rows):
            lines.append("RAW<BLIND: the raw output beats floor_bl there: the unit's fixed offset is smaller than "
                         "its turn-on change, and no calibration from the training power-ups can beat raw")
        if any(r.get("floor_filtered") is not None for r in self.rows):
            lines.append("floors: floor_st static (true parameters, sample by sample), floor_fi filtered "
                         "(+ the best non-causal linear filter), floor_bl blind (floor_st with the training "
                         "drives' turn-on bias: no online estimate); rmse/ff = rmse / floor_fi; rmse/fp = rmse / the "
                         "protocol's floor (floor_bl offline, floor_st with --online)")
        lines.append(head)

        # '-' where a row has no such number: None, or NaN (an axis without a band has no coverage, issue 37)
        def f(v, w, p):
            return f"{'-':>{w}}" if v is None or not np.isfinite(v) else f"{v:>{w}.{p}f}"

        def g(v, w):   # floors and ratios span decades (a floor near 0 where the truth is constant)
            return f"{'-':>{w}}" if v is None or not np.isfinite(v) else f"{v:>{w}.3g}"

        for r in self.rows:
            lines.append(f"{r['trainer']:<8} {r['axis']:<4} {f(r['rmse'], 9, 4)} {f(r['raw_rmse'], 9, 4)} "
                         f"{g(r['floor_static'], 9)} {g(r['floor_filtered'], 9)} {g(r.get('floor_blind'), 9)} "
                         f"{g(floor_ratio(r), 8)} {g(protocol_ratio(r), 8)} "
                         f"{f(r['reduction_pct'], 8, 1)} {f(r['max_error'], 8, 3)} "
                         f"{r['iterations']:>6d} {r['seconds']:>7.2f} {g(r.get('truth_rms'), 9)} "
                         f"{g(r.get('noise_rms'), 8)} {f(r.get('out_of_envelope_pct'), 8, 2)} "
                         f"{g(r.get('sigma_mean'), 8)} {f(r.get('coverage_2sigma'), 6, 3)}  "
                         f"{r.get('stop_reason') or ''}{'  UNEXCITED' if r.get('unexcited') else ''}"
                         f"{'  OFFSET-ONLY' if r.get('train_unexcited') else ''}"
                         f"{'  LINEAR-PART' if r.get('model_kept') == 'linear part' else ''}"
                         f"{'  RAW<BLIND' if r.get('raw_beats_floor_blind') else ''}"
                         f"{'  BEATS-FLOOR' if r.get('beats_floor') else ''}")
        return "\n".join(lines)

    def plot(self, path, *, max_points: int = 4000) -> None:
        plot_report(self, path, max_points=max_points)


#: Below this (m/s^2, 0.1 ug) a floor measures no error but a truth that does not move on the test
#: rows (z on a flat road under kinematic truth, y when cruising straight: spread 1e-8 m/s^2), which
#: the floor's constant term fits; the white noise of the quietest preset alone is ~3e-3 per sample.
NEGLIGIBLE = 1e-6


def protocol_floor(row: Mapping) -> float | None:
    """The floor a row's protocol can reach: ``floor_blind`` offline (a static map from earlier
    power-ups cannot know the new one's turn-on), ``floor_static`` with an online estimate of it
    (``row["online"]`` not ``none``); None where the row has not got it."""
    key = "floor_static" if (row.get("online") or "none") != "none" else "floor_blind"
    v = row.get(key)
    return None if v is None or not v > NEGLIGIBLE else float(v)


def protocol_ratio(row: Mapping) -> float | None:
    """The demo's headline ratio ``rmse / protocol_floor``: 1 is all the protocol allows."""
    fp, rmse = protocol_floor(row), row.get("rmse")
    return None if fp is None or rmse is None else float(rmse) / fp


def floor_ratio(row: Mapping) -> float | None:
    """The headline ratio ``rmse / floor_filtered`` of a row; None without a floor above
    :data:`NEGLIGIBLE`."""
    ff, rmse = row.get("floor_filtered"), row.get("rmse")
    return None if ff is None or rmse is None or not ff > NEGLIGIBLE else float(rmse) / float(ff)
