"""The whole analysis of a static record, simulated or a user's, and its plot.

:func:`load_recording` -- a user's static recording (drive file, CSV or Parquet); :func:`analyze`
-- the Allan curve, its confidence, N/B/K and (for a simulated unit) the configured model's curve,
JSON-able; :func:`plot` -- the curves against the model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from accelcal.core.atomic import atomic_path
from accelcal.core.drive import META_KEY, Drive, import_table
from accelcal.core.errors import BadInput, require_file
from accelcal.core.vocab import AXES
from accelcal.sim.sensor.allan.estimator import (
    CI_METHOD,
    CONFIDENCE,
    MIN_CLUSTERS,
    AllanCurve,
    confidence_interval,
    default_m,
    edf_mix,
    overlapping_adev,
)
from accelcal.sim.sensor.allan.nbk import NBK_CI_METHOD, NBKFit, fit_nbk, nbk_intervals
from accelcal.sim.sensor.allan.theory import code_positions, nominal_terms, rounding_check, theoretical_avar
from accelcal.sim.sensor.noise import FLICKER_FLOOR
from accelcal.sim.sensor.spec import G0

UNITS = {"N": "m/s^2/sqrt(Hz)", "B": "m/s^2", "K": "m/s^2/sqrt(s)", "tau": "s", "adev": "m/s^2"}


GYRO_UNITS = {"N": "rad/s/sqrt(Hz)", "B": "rad/s", "K": "rad/s/sqrt(s)", "tau": "s", "adev": "rad/s"}


#: A user's recording must span this many clusters of tau = 1 s (the N read-off's tau).
MIN_SECONDS = 30.0


# -- a user's recording -------------------------------------------------------------------------
#: a unit "at rest" moves less than this (m/s, speed; encoder counts must not change at all)
REST_SPEED = 0.05


def _check_at_rest(drive, where: str) -> None:
    """BadInput when the record says it moved (speed ``v`` or encoder counts ``enc_counts``): the Allan
    deviation of a moving unit is that of the drive's accelerations, not of the sensor (measured: a
    highway drive gave R^2 -0.82 for the noise fit and exited 0)."""
    if "v" in drive and float(np.abs(np.asarray(drive["v"], dtype=float)).max()) > REST_SPEED:
        v = np.asarray(drive["v"], dtype=float)
        i = int(np.argmax(np.abs(v) > REST_SPEED))
        raise BadInput(f"the unit moves (speed {float(np.abs(v).max()):.3g} m/s; {abs(v[i]):.3g} m/s at row {i}): the "
                       "Allan analysis needs a unit at rest (a static record: `accelcal allan --sensor NAME --hours H` "
                       "simulates one)", source=where, field="column 'v'")
    if "enc_counts" in drive and np.ptp(np.asarray(drive["enc_counts"])) > 0:
        raise BadInput("the wheel turns (enc_counts changes): the Allan analysis needs a unit at rest", source=where,
                       field="column 'enc_counts'")


def load_recording(path, mapping=None, prefix: str = "a_raw") -> tuple[np.ndarray, float, dict]:
    """A user's static recording: ``(a_raw (n, 3), fs, info)`` (``prefix="w_raw"``: the gyro's
    columns instead; ``info["has_gyro"]`` says whether the file has them).

    A drive file (Parquet with accelcal metadata, no ``mapping``) is read as it is; anything else
    goes through :func:`accelcal.core.drive.import_table` with ``mapping`` (``--map``, as
    ``accelcal import``). BadInput, naming the file and the field, when a value is not finite,
    the time is not uniform (a step off the median by more than 5 %: the Allan deviation needs
    one sample period), or the record spans less than :data:`MIN_SECONDS` (30 clusters of
    tau = 1 s, where N is read).
    """
    p = Path(path)
    where = require_file(p, "a drive file or a .csv/.parquet recording")
    is_drive = False
    if mapping is None and p.suffix.lower() in (".parquet", ".pq"):
        try:
            is_drive = META_KEY in (pq.read_schema(p).metadata or {})
        except Exception:  # not Parquet at all: import_table says so in its own words
            is_drive = False
    drive = Drive.load(p) if is_drive else import_table(p, mapping)
    _check_at_rest(drive, where)
    t = np.asarray(drive["t"], dtype=float)
    dt = np.diff(t)
    step = float(np.median(dt))
    off = np.abs(dt / step - 1.0)
    if (off > 0.05).any():
        i = int(np.argmax(off > 0.05))
        raise BadInput(f"time is not uniform: step {dt[i]:.6g} s at row {i + 1} against the median step "
                       f"{step:.6g} s (gaps or jitter; the Allan deviation needs a uniform rate)",
                       source=where, field="column 't'")
    fs = 1.0 / step
    span = len(t) * step
    if span < MIN_SECONDS:
        raise BadInput(f"spans {span:.3g} s ({len(t)} rows at {fs:.4g} Hz); the Allan analysis needs at least "
                       f"{MIN_SECONDS:g} s ({MIN_CLUSTERS} clusters of tau = 1 s)", source=where, field="column 't'")
    a_raw = drive.stack(prefix)
    info = {"source": str(path), "kind": "drive" if is_drive else "recording", "fs_hz": fs, "n_samples": len(t),
            "duration_s": span, "mapping": drive.meta.get("mapping") if not is_drive else None,
            "has_gyro": all(f"w_raw_{a}" in drive for a in AXES)}
    return a_raw, fs, info


# -- the analysis ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class AxisAnalysis:
    """One axis: the estimated curve, its interval, the fit, and (simulated units) the theory."""

    curve: AllanCurve
    fit: NBKFit
    ci: tuple[np.ndarray, np.ndarray]
    theory: dict[str, np.ndarray] | None
    nominal: dict | None

    @property
    def theory_total(self) -> np.ndarray | None:
        return None if self.theory is None else sum(self.theory.values())


def _finite(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def analyze(a_raw: np.ndarray, fs: float, unit=None, *, confidence: float = CONFIDENCE,
            intervals: bool = True) -> tuple[dict, dict[str, AxisAnalysis]]:
    """Per-axis Allan curves, confidence intervals and N/B/K fits of an (n, 3) static series.

    With ``unit`` (a simulated unit), also the theoretical curve of its whole configured noise
    model (:func:`theoretical_avar`), the ratio estimated / theoretical per tau, and
    ``curve_max_ratio_error``: max over taus with >= :data:`MIN_CLUSTERS` clusters of
    ``|estimated / theoretical - 1|`` per axis and overall. The N/B/K ``configured`` values are
    then the same fit applied to the theoretical curve (so every term counts, Gauss-Markov and
    quantization included), ``nominal`` the spec's own N, B, K. Without ``unit`` (a recording)
    there is no theory; the intervals come from the fitted model's noise mix.
    Returns ``(JSON-able result, {axis: AxisAnalysis})``.
    """
    a_raw = np.asarray(a_raw, dtype=float)
    n = len(a_raw)
    m = default_m(n)
    theory = (theoretical_avar(unit, m[2 * m <= n], fs, code_positions(a_raw, unit, fs))
              if unit is not None else None)
    nominal = nominal_terms(unit) if unit is not None else None
    rounding = rounding_check(unit, fs) if unit is not None else None
    axes, analyses, worst = {}, {}, []
    for i, ax in enumerate(AXES):
        curve = overlapping_adev(a_raw[:, i], fs, m)
        fit = fit_nbk(curve)
        th = {k: v[i] for k, v in theory.items()} if theory is not None else None
        mix = th if th is not None else fit.terms(curve.tau)
        edf = edf_mix(mix, curve.m, n)
        lo, hi = confidence_interval(curve.adev, edf, confidence)
        an = AxisAnalysis(curve=curve, fit=fit, ci=(lo, hi), theory=th, nominal=nominal[ax] if nominal else None)
        analyses[ax] = an
        total = an.theory_total
        rows = []
        for j in range(len(curve.m)):
            row = {"tau": float(curve.tau[j]), "m": int(curve.m[j]), "clusters": int(curve.clusters[j]),
                   "edf": float(edf[j]), "adev": float(curve.adev[j]), "ci": [float(lo[j]), float(hi[j])]}
            if total is not None:
                t = math.sqrt(float(total[j]))
                row["theory"] = t
                row["ratio"] = float(curve.adev[j]) / t if t > 0 else None
            rows.append(row)
        d: dict = {"curve": rows}
        if total is not None:
            sel = (curve.clusters >= MIN_CLUSTERS) & (total > 0)
            err = float(np.max(np.abs(curve.adev[sel] / np.sqrt(total[sel]) - 1.0))) if sel.any() else None
            d["curve_max_ratio_error"] = err
            d["curve_within_ci"] = (float(np.mean((np.sqrt(total[sel]) >= lo[sel]) & (np.sqrt(total[sel]) <= hi[sel])))
                                    if sel.any() else None)
            if err is not None:
                worst.append(err)
            d["theory_terms"] = {k: np.sqrt(v).tolist() for k, v in th.items() if np.any(v > 0)}
            cfit = fit_nbk(AllanCurve(tau=curve.tau, adev=np.sqrt(total), m=curve.m, edf=curve.edf, n=n)) \
                if np.any(total > 0) else None
        ci = nbk_intervals(fit, n, fs, confidence) if intervals else {k: [None, None] for k in "NBK"}
        for k in "NBK":
            est = getattr(fit, k)
            entry = {"estimated": est, "ci": [_finite(v) for v in ci[k]]}
            if total is not None:
                conf = getattr(cfit, k) if cfit is not None else 0.0
                entry["configured"] = conf if conf > 0 else None
                entry["nominal"] = an.nominal[k]
                entry["ratio"] = est / conf if conf > 0 else None
            d[k] = entry
        d["fit"] = fit.to_dict()
        if nominal is not None:
            d["configured_terms"] = an.nominal
            d["rounding"] = rounding[i]
        axes[ax] = d
    result = {"axes": axes, "units": dict(UNITS), "confidence": confidence, "ci_method": CI_METHOD,
              "nbk_ci_method": NBK_CI_METHOD if intervals else None, "min_clusters": MIN_CLUSTERS}
    if unit is not None:
        result["curve_max_ratio_error"] = max(worst) if worst else None
        result["theory"] = ("sum of the configured terms' exact Allan variances (white, Gauss-Markov and 1/f through "
                            "the sensor's low-pass; random walk; 'round' quantization exact for the white noise "
                            "at the code positions the record sat at (1-s block means), 3 Q^2/tau^2 for "
                            "'error-feedback'; the slow terms are taken as unrounded, which holds to about "
                            "axes.*.rounding.gain_bound, small once the noise spans a few codes)")
    return result, analyses


# -- output ----------------------------------------------------------------------------------------
UG = 1e6 / G0  # m/s^2 -> ug: the table and the plot are in ug, the JSON in SI


def plot(analyses: dict[str, AxisAnalysis], path, title: str = "", confidence: float = CONFIDENCE) -> None:
    """Allan deviation per axis in ug: the estimate with its confidence band, the theoretical
    curve of the configured model (simulated units), and the configured (or, for a recording,
    the estimated) N/B/K lines -- the B line is drawn where 1/f noise puts it, at 0.664 B."""
    import matplotlib  # 0.24 s CPU at start-up, only needed with --plot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 3, figsize=(15, 4.8), sharey=True)
    for ax_plot, (ax, an) in zip(axs, analyses.items()):
        c, t = an.curve, an.curve.tau
        ax_plot.fill_between(t, an.ci[0] * UG, an.ci[1] * UG, color="0.8", lw=0,
                             label=f"{100 * confidence:g} % interval (chi-square, EDF)")
        ax_plot.loglog(t, c.adev * UG, "k.", ms=4, label="estimated (overlapping ADEV)")
        if an.theory is not None:
            ax_plot.loglog(t, np.sqrt(an.theory_total) * UG, "C3-", lw=1.5, label="theory, every configured term")
            nom, who = an.nominal, "configured"
        else:
            ax_plot.loglog(t, an.fit.model(t) * UG, "C3-", lw=1.5, label="N/B/K fit")
            nom, who = {"N": an.fit.N, "B": an.fit.B, "K": an.fit.K}, "estimated"
        if nom.get("N"):
            ax_plot.loglog(t, nom["N"] / np.sqrt(t) * UG, "C0--", lw=1,
                           label=f"{who} N/sqrt(tau), N = {nom['N'] * UG:.3g} ug/rtHz")
        if nom.get("B"):
            ax_plot.loglog(t, np.full_like(t, FLICKER_FLOOR * nom["B"] * UG), "C2--", lw=1,
                           label=f"0.664 B ({who} B = {nom['B'] * UG:.3g} ug)")
        if nom.get("K"):
            ax_plot.loglog(t, nom["K"] * np.sqrt(t / 3.0) * UG, "C1--", lw=1,
                           label=f"{who} K sqrt(tau/3), K = {nom['K'] * UG:.3g} ug/rts")
        pos = c.adev[c.adev > 0]
        if len(pos):
            ax_plot.set_ylim(pos.min() * UG / 3, pos.max() * UG * 3)
        ax_plot.set_title(f"{title} {ax} axis".strip())
        ax_plot.set_xlabel("tau [s]")
        ax_plot.grid(True, which="both", alpha=0.3)
        ax_plot.legend(fontsize=7)
    axs[0].set_ylabel("Allan deviation [ug]")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
