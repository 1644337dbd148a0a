"""Stage 6 of ``calibrate``: the :class:`accelcal.calib.report.CalibrationReport`, with the call's
``info`` (what was trained on and scored against, how the drives were cut and checked, what the
drives say of their attitude, the per-drive offsets, the floors' other keys)."""
from __future__ import annotations

import time

from accelcal.calib import inband
from accelcal.calib.model import CalibrationModel
from accelcal.calib.protocol import drive_name, encoder_ends, masked_rows
from accelcal.calib.report import FLOOR_KEYS, CalibrationReport
from accelcal.calib.stages.prepare import Prepared
from accelcal.calib.stages.score import band_json


def report(prep: Prepared, rows: list[dict], models: dict[str, CalibrationModel], predictions: dict,
           found: dict | None, t_start: float) -> CalibrationReport:
    """The call's report; ``t_start``: its ``time.perf_counter()`` at the start (``info["wall_s"]``)."""
    opts, columns, blocks, spec, net = prep.opts, prep.columns, prep.blocks, prep.spec, prep.net
    train, test, axes, ends_s = prep.train, prep.test, opts.axes, opts.encoder_ends_s
    tr, va, te = blocks.tr, blocks.va, blocks.te
    info = {"n_train": len(tr["t"]), "n_val": len(va["t"]), "n_test": len(te["t"]), "fractions": list(prep.fractions),
            "network": list(net.sizes), "skip": net.skip, "n_params": net.n_params, "seed": int(opts.seed),
            "device": str(opts.device), "test_drives": "separate" if test else ("fold" if opts.split is not None else "last block"),
            "timing": columns.timing, "scored_against": columns.scored_against,
            "truth_columns": list(columns.truth), "target_columns": list(columns.target),
            "truth_note": columns.note, "sample_rate_hz": prep.rate,
            "band_hz": band_json(prep.score_band), "reference_band_hz": band_json(columns.band_hz),
            "band_filter": None if prep.score_band is None else inband.describe(),
            "fit_band_hz": band_json(opts.fit_band), "constant": opts.constant, "split": "fold" if opts.split is not None else "fractions",
            "units": [list(u) for u in prep.units], "allow_other_unit": bool(opts.allow_other_unit),
            "same_drive": [list(p) for p in prep.same],
            "masked_rows": {k: v for k, v in ((drive_name(d, i), masked_rows(d, spec, axes))
                                              for i, d in enumerate([*train, *(test or [])])) if v},
            "attitude": _attitude(train, opts.reference, axes),
            "level": prep.levelled,
            "encoder_ends": None if not ends_s else {
                "seconds": ends_s, "rows": {drive_name(d, i): int((~encoder_ends(d, columns, ends_s)).sum())
                                            for i, d in enumerate(train)}},
            "envelope_extension": prep.extension is not None and not net.skip,
            "train_unexcited": "".join(sorted(prep.offsets or {})),
            "turn_on_sigma": None if prep.turn_on is None else prep.turn_on.tolist(),
            "drive_offsets": bool(opts.drive_offsets),
            "power_ups": 1 if prep.ctx.groups is None else int(prep.ctx.groups.max()) + 1,
            "offsets": {n: m.info["drive_offsets"] for n, m in models.items() if "drive_offsets" in m.info} or None,
            "online": opts.online,
            "out_of_envelope_pct": {r["trainer"]: r["out_of_envelope_pct"] for r in rows},
            "floor": None if found is None else {k: v for k, v in found.items() if k not in FLOOR_KEYS},
            "wall_s": time.perf_counter() - t_start}
    test_signals = {"t": te["t"], "truth": te["E"], "raw": te["raw"], "predictions": predictions,
                    "reference": te["T"]}
    return CalibrationReport(rows, models, axes, opts.reference, spec.to_dict(), test_signals, info)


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
        att = d.record.attitude
        if att is None or not isinstance(att.get("apparent_scale"), (list, tuple)):
            continue
        scale = att["apparent_scale"]
        out[drive_name(d, i)] = {"apparent_scale": {a: scale["xyz".index(a)] for a in axes},
                                 "pitch_gradient_deg_per_g": att.get("pitch_gradient_deg_per_g"),
                                 "roll_gradient_deg_per_g": att.get("roll_gradient_deg_per_g")}
    return out or None
