"""The ladder's text: ``ladder.md`` (:func:`report_markdown`, a table per preset) and the printed
crossover lines (:func:`crossover_line`), from :func:`accelcal.evaluate.ladder.summarize`'s result."""
from __future__ import annotations

#: the table's mark of a rung outside the preset's datasheet (:func:`accelcal.evaluate.datasheet.rung_outside`)
OUTSIDE = "†"


def _p(p) -> str:
    return "n/a" if p is None else (f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}")


def _datasheet_line(sp: dict, res: dict) -> str:
    ds = res["datasheet"]
    if sp["vary"] in ("scale.quadratic_pct_fs", "scale.cubic_pct_fs"):
        if ds["nonlinearity_pct_fs"] is None:
            return f"No datasheet nonlinearity on record for `{res['sensor']}` ({ds['source']}): no rung is judged."
        return (f"{OUTSIDE} outside the datasheet: the climbed term at full scale exceeds the part's nonlinearity, "
                f"{ds['nonlinearity_pct_fs']:g} % FS ({ds['basis']}: {ds['source']}).")
    if sp["vary"] == "drive.temp_swing_c":
        if ds["operating_c"] is None:
            return f"No operating temperature range on record for `{res['sensor']}`: no rung is judged."
        lo, hi = ds["operating_c"]
        return f"{OUTSIDE} outside the datasheet: a drive leaves the operating range {lo:g} to {hi:g} degC."
    return f"No datasheet range applies to `{sp['vary']}`: no rung is judged."


def crossover_sentence(sp: dict, res: dict) -> str:
    """The corrected crossover of one preset, in words."""
    c, h = res["crossover"], res["holm"]
    if c is None:
        top = res["rungs"][-1]
        return (f"**Crossover (Holm, alpha {h['alpha']:g} over {h['m']} rungs):** none: the top rung is not "
                f"rejected (p {_p(top['p'])}, Holm-adjusted {_p(top['p_holm'])}), so LM's advantage is not "
                f"shown to hold up the ladder" + (f"; rejected: {', '.join(f'{v:g}' for v in h['rejected'])}."
                                                   if h["rejected"] else "."))
    mark = f" {OUTSIDE} (outside the datasheet)" if c["outside_datasheet"] else ""
    return (f"**Crossover (Holm, alpha {h['alpha']:g} over {h['m']} rungs):** {sp['vary']} = {c['rung']:g}"
            f"{mark}, room {c['room']:.3g} on {sp['ratio_axis']}: LM/fir {c['lm_over_fir']:.3f}, one-sided p "
            f"{_p(c['p'])}, Holm-adjusted {_p(c['p_holm'])}; it and every rung above it rejected.")


def trend_sentence(res: dict) -> str:
    t = res["trend"]
    tau = "n/a" if t["kendall_tau"] is None else f"{t['kendall_tau']:.2f}"
    steps = (f"{len(t['steps_down'])} pair(s) of rungs with CIs wholly apart downwards, "
             f"{len(t['steps_up'])} upwards")
    return f"**Trend:** {t['verdict']} (Kendall tau {tau} of the rung against the mean log LM/fir, p {_p(t['p'])}; {steps})."


def report_markdown(result: dict) -> str:
    sp = result["spec"]
    axis = sp["ratio_axis"]
    lines = [f"# Ladder: {result['ladder']}", "", sp.get("about") or "", "",
             f"Presets {', '.join(f'`{p}`' for p in result['presets'])} with {sp['base'] or 'no overrides'}"
             + (f" and --set {sp['sensor_overrides']} on every rung" if sp.get("sensor_overrides") else "")
             + "; "
             f"climbing `{sp['vary']}`. Per seed (unit) {', '.join(sp['train'])} train (one power-up each, "
             f"per-drive offsets), {sp['test']} tests (a new power-up), {sp['truth']} truth, features "
             f"`{sp['features']}`, LM with {sp['hidden']} hidden units against fir, axes {sp['axes']}; "
             f"{sp['seeds']} seeds. p: one-sided paired t on the per-seed log LM/fir (Wilcoxon signed-rank "
             "beside it); Holm over each preset's rungs (accelcal/evaluate/ladder_stats.py).", ""]
    for name in result["presets"]:
        res = result["by_preset"][name]
        lines += [f"## `{name}`", "",
                  f"| {sp['vary']} | room on {axis} (nonlinear / white) | LM/fir | 95 % CI | p (t) | p (Wilcoxon) | "
                  "Holm-adjusted p | LM wins | LM RMSE | fir RMSE | test drive span (K) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in res["rungs"]:
            ci = "n/a" if r["ci95"] is None else f"{r['ci95'][0]:.3f}–{r['ci95'][1]:.3f}"
            room = "n/a" if r["room"] is None else f"{r['room']:.3g}"
            mark = f" {OUTSIDE}" if r["outside_datasheet"] else ""
            rej = " (rejected)" if r["holm_reject"] else ""
            lines.append(f"| {r['rung']:g}{mark} | {room} | {r['lm_over_fir']:.3f} | {ci} | {_p(r['p'])} | "
                         f"{_p(r['p_wilcoxon'])} | {_p(r['p_holm'])}{rej} | {r['wins']}/{r['rows']} | "
                         f"{r['lm_rmse']:.4g} | {r['fir_rmse']:.4g} | {r['temp_span_c']:.1f} |")
        first = res["first_ci_below_1"]
        lines += ["", _datasheet_line(sp, res), "", crossover_sentence(sp, res), "", trend_sentence(res), "",
                  "Uncorrected, the first rung whose 95 % CI lies below 1: "
                  + ("none." if first is None else f"{first['rung']:g}."), ""]
    return "\n".join(lines)


def crossover_line(result: dict) -> str:
    """One line per preset: the corrected crossover and the trend verdict."""
    vary, out = result["spec"]["vary"], []
    for name in result["presets"]:
        res = result["by_preset"][name]
        c, t = res["crossover"], res["trend"]
        trend = f"trend {t['verdict']}" + ("" if t["p"] is None else f" (Kendall tau {t['kendall_tau']:.2f}, "
                                                                     f"p {_p(t['p'])})")
        if c is None:
            out.append(f"crossover {name}: none (Holm over {res['holm']['m']} rungs: the top rung of "
                       f"{result['ladder']} is not rejected); {trend}")
        else:
            out.append(f"crossover {name}: {vary} = {c['rung']:g}"
                       + (" (outside the datasheet)" if c["outside_datasheet"] else "")
                       + f", room {c['room']:.3g} (nonlinear residual / white noise on "
                       f"{result['spec']['ratio_axis']}): LM/fir {c['lm_over_fir']:.3f}, p {_p(c['p'])}, "
                       f"Holm-adjusted {_p(c['p_holm'])}; {trend}")
    return "\n".join(out)
