"""The figures read by a person (issue 40): legends beside the data, never on it; no colour twice for
two series of one axes; positive quantities on axes from 0 or logarithmic, with no negative tick; an
error panel where outputs overlap; every drive and every marker in a legend. Read from the
matplotlib Figure each plot function builds before it saves."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.colors import to_hex  # noqa: E402

from accelcal.calib.api import calibrate  # noqa: E402
from accelcal.calib.plot_style import palette, rolling_rmse  # noqa: E402
from accelcal.calib.plots import report_figure  # noqa: E402
from accelcal.calib.synthetic import synthetic_drive  # noqa: E402
from accelcal.evaluate import drive_stats, paper  # noqa: E402
from accelcal.evaluate.ladder_plot import ladder_figure  # noqa: E402

FEW = {"lm": {"epochs": 3}, "gn": {"epochs": 3}, "gd": {"epochs": 3}}


@pytest.fixture(scope="module")
def report():
    train, test = synthetic_drive(1500, seed=21), synthetic_drive(600, seed=22)
    return calibrate([train], test=[test], trainers="lm,gn,gd,fir,linear", axes="xyz", options=FEW)


def _drawn(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _data_axes(fig):
    return [a for a in fig.axes if a.lines or a.collections or a.patches]


def _legends(fig):
    return [a.get_legend() for a in fig.axes if a.get_legend() is not None] + list(fig.legends)


def assert_legends_off_the_data(fig):
    """No legend's box overlaps the data area of any axes, and each lies inside the figure."""
    r = _drawn(fig)
    legends = _legends(fig)
    assert legends, "the figure has no legend"
    page = fig.bbox
    for leg in legends:
        box = leg.get_window_extent(r)
        assert page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1 and page.y0 - 1 <= box.y0 and box.y1 <= page.y1 + 1, \
            f"legend {box} leaves the figure {page}"
        for ax in _data_axes(fig):
            a = ax.get_window_extent(r)
            inter = min(box.x1, a.x1) - max(box.x0, a.x0), min(box.y1, a.y1) - max(box.y0, a.y0)
            assert not (inter[0] > 1 and inter[1] > 1), f"a legend covers the data of {_name(ax)!r}"


def _name(ax):
    return ax.get_title() or ax.get_title(loc="left") or ax.get_label()


def _style(line):
    return to_hex(line.get_color()), line.get_linestyle()


def assert_no_colour_twice(ax, *, styles=False):
    """The labelled lines of ``ax`` have distinct colours (``styles``: distinct colour and line style)."""
    lines = [ln for ln in ax.lines if not ln.get_label().startswith("_")]
    keys = [_style(ln) if styles else to_hex(ln.get_color()) for ln in lines]
    assert len(keys) == len(set(keys)), f"{_name(ax)!r}: a colour serves two series: {keys}"


def test_the_palette_never_repeats_and_avoids_what_is_taken():
    for n in (1, 5, 17, 18, 40):
        p = palette(n)
        assert len(p) == n == len(set(p))
    assert "#1f77b4" not in palette(5, avoid=["#1f77b4"])


def test_rolling_rmse_is_the_rms_over_the_window_and_skips_left_out_rows():
    e = np.array([3.0, 4.0, np.nan, 0.0, 0.0])
    got = rolling_rmse(e, 2)
    assert got[1] == pytest.approx(np.sqrt((9 + 16) / 2)) and got[2] == pytest.approx(4.0)


def test_cal_png_has_an_error_panel_per_axis_with_one_line_per_trainer_and_legends_beside(report):
    fig = report_figure(report)
    try:
        names = [n for n in report.test["predictions"] if report.models[n].calibrates]
        errors = [a for a in fig.axes if a.get_label().startswith("error ")]
        assert [a.get_label() for a in errors] == [f"error {a}" for a in report.axes]
        for e in errors:
            trainer_lines = [ln for ln in e.lines if ln.get_label().split(":")[0] in names]
            assert len(trainer_lines) == len(names)
            assert e.get_yscale() == "log" or e.get_ylim()[0] >= 0       # an RMSE is >= 0
        for ax in fig.axes:
            assert_no_colour_twice(ax, styles=True)
        for ax in fig.axes[:2 * len(report.axes)]:
            assert_no_colour_twice(ax)
        assert_legends_off_the_data(fig)
        assert_texts_apart_and_log_labels_distinct(fig)
    finally:
        plt.close(fig)


def assert_texts_apart_and_log_labels_distinct(fig):
    """The figure's fixed margins (calib/plots.py) leave every title, axis label and tick label at least 4 px
    clear of every other axes' and of the suptitle; a log axis never prints two ticks alike (one significant digit
    read "3e-02" on each tick of a training curve spanning 0.028-0.034)."""
    r = _drawn(fig)
    texts = []
    for i, a in enumerate(fig.axes):
        (x0, x1), (y0, y1) = sorted(a.get_xlim()), sorted(a.get_ylim())
        own = [a.title, a._left_title, a._right_title, a.xaxis.label, a.yaxis.label,   # tick labels: those in view
               *[t for t in a.get_xticklabels() if x0 <= t.get_position()[0] <= x1],
               *[t for t in a.get_yticklabels() if y0 <= t.get_position()[1] <= y1]]
        texts += [(i, t.get_window_extent(r).padded(2)) for t in own if t.get_visible() and t.get_text()]
        for axis, scale in ((a.xaxis, a.get_xscale()), (a.yaxis, a.get_yscale())):
            if scale == "log":
                lo, hi = sorted(axis.get_view_interval())
                shown = [t.get_text() for t in axis.get_ticklabels(which="both")
                         if t.get_text() and lo <= t.get_position()[axis is a.yaxis] <= hi]
                assert len(shown) == len(set(shown)), f"{a.get_title()!r}: tick labels alike {shown}"
    if fig._suptitle is not None:
        texts.append((-1, fig._suptitle.get_window_extent(r).padded(2)))
    for k, (i, box) in enumerate(texts):
        for j, other in texts[k + 1:]:
            assert i == j or not box.overlaps(other), f"a text of panel {i} overlaps one of panel {j}"


def _stats(n_sim, n_rec):
    rng = np.random.default_rng(0)

    def hist(edges):
        f = rng.random(len(edges) - 1)
        return {"edges": list(edges), "fraction": list(f / f.sum())}

    sims = [{"path": f"/d/sim{i}.parquet", "scenario": "slalom", "seed": i, "truth_mode": "dynamic",
             "accel_source": "a_kin", "speed_hist": hist(drive_stats.SPEED_EDGES),
             "accel_long_hist": hist(drive_stats.ACCEL_EDGES), "accel_lat_hist": hist(drive_stats.ACCEL_EDGES)}
            for i in range(n_sim)]
    recs = [{"path": f"/d/log{i}.parquet", "scenario": None, "seed": None, "truth_mode": None,
             "accel_source": "a_raw", "accel_long_hist": hist(drive_stats.ACCEL_EDGES),
             "accel_lat_hist": hist(drive_stats.ACCEL_EDGES)} for i in range(n_rec)]
    return sims + recs


def test_drives_png_names_every_drive_recordings_too_in_one_colour_each():
    stats = _stats(10, 3)       # 13 drives: more than matplotlib's default cycle of 10
    fig = drive_stats.figure(stats)
    try:
        legends = _legends(fig)
        labels = [t.get_text() for leg in legends for t in leg.get_texts()]
        assert len(labels) == len(stats)
        assert sum("recording" in t for t in labels) == 3
        for i in range(3):
            assert any(f"log{i}" in t for t in labels)
        colours = [to_hex(h.get_color()) for leg in legends for h in leg.legend_handles]
        assert len(set(colours)) == len(stats)
        for ax in fig.axes:
            drawn = [to_hex(p.get_edgecolor()) for p in ax.patches]
            assert len(drawn) == len(set(drawn)), "a colour serves two drives"
            assert set(drawn) <= set(colours)           # the legend's colour is the drive's in every panel
            assert ax.get_ylim()[0] == 0.0
        assert "log0" in fig.axes[0].get_title()        # the speed panel says which drives it lacks
        assert_legends_off_the_data(fig)
    finally:
        plt.close(fig)


def _ladder_result():
    rungs = []
    for rung, room, mean, lo, hi, seeds in ((0.0, 0.05, 1.0, 0.98, 1.02, [0.99, 1.01]),
                                            (1.0, 7.4, 0.139, -0.084, 0.362, [0.12, 0.16]),
                                            (1.1, 7.6, 0.135, 0.05, 0.2, [0.13, 0.14]),   # on rung 1
                                            (2.0, 14.8, 0.071, -0.025, 0.167, [0.06, 0.08])):
        rungs.append({"rung": rung, "room": room, "lm_over_fir": mean, "ci95": [lo, hi], "per_seed": seeds,
                      "outside_datasheet": rung > 0.5})
    one = {"rungs": rungs, "crossover": {"room": 7.4, "rung": 1.0, "lm_over_fir": 0.139},
           "trend": {"verdict": "decreasing"}}
    return {"ladder": "tiny", "presets": ["tiny"], "by_preset": {"tiny": one},
            "spec": {"vary": "scale.quadratic_pct_fs", "ratio_axis": "y"}}


def test_ladder_png_axes_start_where_the_quantities_do_and_labels_do_not_collide():
    fig = ladder_figure(_ladder_result())
    try:
        (ax,) = fig.axes
        r = _drawn(fig)
        assert ax.get_yscale() == "log" or ax.get_ylim()[0] >= 0
        assert ax.get_ylim()[0] > 0 and ax.get_xlim()[0] >= 0
        for axis, (lo, hi) in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
            shown = [t for t in axis.get_majorticklocs() if lo <= t <= hi]
            assert shown and min(shown) >= 0, f"a negative tick on a positive axis: {shown}"
            texts = [t.get_text() for t in axis.get_ticklabels() if t.get_text()]
            assert not any(t.lstrip().startswith(("-", "\u2212")) for t in texts), texts
        boxes = [t.get_window_extent(r) for t in ax.texts]
        assert boxes
        for i, a in enumerate(boxes):
            assert not any(a.overlaps(b) for b in boxes[i + 1:]), "two rung labels overlap"
        # the marker of a CI cut at the axis' edge is explained
        legend = [t.get_text() for t in ax.get_legend().get_texts()]
        assert any("0 or below" in t for t in legend)
        # rungs outside the datasheet: hollow markers on those three, a shaded band, both in the legend
        hollow = [ln for ln in ax.lines if ln.get_label().startswith("LM / fir, rung outside")]
        assert len(hollow) == 1 and len(hollow[0].get_xdata()) == 3 and hollow[0].get_markerfacecolor() in ("white", "w")
        assert any("rooms of the rungs outside the datasheet" in t.replace("\n", " ") for t in legend) and ax.patches
        assert "trend: decreasing" in ax.get_title()
        assert_legends_off_the_data(fig)
    finally:
        plt.close(fig)
    two = _ladder_result()
    two["presets"] = ["tiny", "tiny2"]
    two["by_preset"]["tiny2"] = two["by_preset"]["tiny"]
    fig = ladder_figure(two)
    try:
        assert len(fig.axes) == 2 and "tiny2" in fig.axes[1].get_title()      # one panel per preset
        assert_legends_off_the_data(fig)
    finally:
        plt.close(fig)


def test_table1_png_explains_its_markers_has_an_error_panel_and_keeps_the_legends_off(report):
    rows = [{"method": m, "rmse_per_seed": [0.02 + 0.01 * k], "rmse_mean": 0.02 + 0.01 * k, "rmse_ci95": None,
             "paper_rmse": paper.PAPER_TABLE.get(m, (None,))[0]} for k, m in enumerate(paper.METHODS)]
    result = {"rows": rows, "seeds": [0], "scored_against": "f_band", "floor_static": {"mean": 0.01},
              "per_seed": [{"floor_static": 0.01}]}
    fig = paper.paper_figure([report], result)
    try:
        scatter = fig.axes[1]
        used = {"o", "x"} | {"s"}      # seeds (points), the paper (x), the mean (square)
        explained = {h.get_marker() for h in scatter.get_legend().legend_handles}
        assert used <= explained
        err = fig.axes[3]
        assert len([ln for ln in err.lines if ln.get_label().split(":")[0] in paper.METHODS]) == len(paper.METHODS)
        assert err.get_yscale() == "log"
        for ax in (fig.axes[0], fig.axes[2], fig.axes[3]):
            assert_no_colour_twice(ax)
        assert_legends_off_the_data(fig)
    finally:
        plt.close(fig)


def test_view_png_gives_models_colours_of_their_own_and_one_legend_off_the_panels(report):
    from accelcal.viewer.png import FIXED, drive_figure

    drive = synthetic_drive(600, seed=23)
    models = {k: report.models[k] for k in ("lm", "linear")}
    fig = drive_figure(drive, models)
    try:
        fixed = {to_hex(v) for v in FIXED.values()}
        for ax in fig.axes:
            lines = [ln for ln in ax.lines if not ln.get_label().startswith("_")]
            keys = [(*_style(ln), ln.get_marker()) for ln in lines]
            assert len(keys) == len(set(keys)), f"{_name(ax)!r}: two series look alike: {keys}"
            for ln in lines:
                if ln.get_label() in models:
                    assert to_hex(ln.get_color()) not in fixed, f"{ln.get_label()} takes a fixed series' colour"
        errors = [a for a in fig.axes if a.get_title().startswith("error ")]
        assert len(errors) == 3 and all(a.get_yscale() == "log" for a in errors)
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert {"lm", "linear", "raw", "truth"} <= set(labels) and len(labels) == len(set(labels))
        assert_legends_off_the_data(fig)
    finally:
        plt.close(fig)


def test_the_demos_summary_panel_gives_each_axis_a_colour_no_trainer_has(report):
    rows = [{"trainer": t, "axis": a, "rmse_mean": 0.01 * (k + 1), "rmse_ci95": 0.001, "unexcited": a == "z", "n": 3}
            for k, t in enumerate(("lm", "fir", "linear")) for a in report.axes]
    fig = report_figure(report, summary_rows=rows)
    try:
        (bars,) = [a for a in fig.axes if a.get_title(loc="left").startswith("mean over 3 repeats")]
        bar_colours = {to_hex(p.get_facecolor()) for p in bars.patches}
        trainer_colours = {to_hex(ln.get_color()) for a in fig.axes if a.get_label().startswith("signal ")
                           for ln in a.lines if ln.get_label() in ("lm", "fir", "linear")}
        assert len(bar_colours) == len(report.axes) and not bar_colours & trainer_colours
        assert_legends_off_the_data(fig)
    finally:
        plt.close(fig)


def test_a_log_axis_narrower_than_a_decade_prints_distinct_labels():
    """A training curve from 0.028 to 0.034 m/s^2 (seen on `calibrate --axes x --features paper`): with one
    significant digit every label read "3e-02"."""
    from accelcal.calib.plots import _plain_log_labels

    fig, ax = plt.subplots()
    try:
        ax.plot([1, 2, 3], [0.034, 0.031, 0.028])
        ax.set_yscale("log")
        _plain_log_labels(ax)
        assert_texts_apart_and_log_labels_distinct(fig)
        lo, hi = ax.get_ylim()
        shown = [float(t.get_text()) for t in ax.yaxis.get_ticklabels(which="both")
                 if t.get_text() and lo <= t.get_position()[1] <= hi]
        assert len(shown) >= 3 and all(lo <= v <= hi for v in shown), shown     # labelled, and by their value
    finally:
        plt.close(fig)
