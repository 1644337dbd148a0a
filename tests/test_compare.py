"""`accelcal compare` and accelcal.real.bands: band RMS against closed forms and a second estimator.

Oracles (none of them the code's own numbers):
* a sum of sinusoids: a band's RMS is sqrt(sum A_i^2 / 2) over the tones inside it (the mean square of
  A sin(wt + p) is A^2 / 2);
* white noise of standard deviation sigma sampled at fs: its one-sided PSD is flat at 2 sigma^2 / fs, so
  a band of width W holds sigma^2 W / (fs / 2) (the variance spread evenly over 0..fs/2);
* a second implementation written here: the periodogram of the whole record (one FFT, no window, no
  averaging) summed over the band's bins, on coloured noise (a different estimator of the same
  integral, Parseval: sum |X_k|^2 = N sum x_n^2).
"""
from __future__ import annotations

import hashlib
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.real import bands as B

LABELS = [B.band_label(b) for b in B.BANDS]


def _tones(t, tones, offset=0.0):
    rng = np.random.default_rng(1)
    return offset + sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f, a in tones)


def _cols(t, x, y=None, z=None, **extra):
    y = np.zeros_like(t) if y is None else y
    z = np.zeros_like(t) if z is None else z
    return {"t": t, "a_raw_x": x, "a_raw_y": y, "a_raw_z": z, **extra}


def _expected(tones, fs):
    """sqrt(sum A^2 / 2) of the tones inside each band (the last band up to fs / 2)."""
    out = []
    for lo, hi in B.BANDS:
        hi = fs / 2 if hi is None else hi
        out.append(np.sqrt(sum(a * a / 2 for f, a in tones if lo <= f < hi)))
    return np.array(out)


# -- numerics: closed forms -------------------------------------------------------------------------
#: one or two tones per band, each at least 0.25 Hz (two 0.125 Hz bins, the Hann main lobe's half width)
#: from an edge
TONES = [(0.22, 0.8), (1.1, 0.5), (3.3, 0.3), (7.1, 0.2), (12.6, 0.1), (16.3, 0.15), (27.4, 0.05), (42.2, 0.08)]


def test_sinusoids_give_sqrt_sum_of_half_squares_per_band():
    fs = 100.0
    t = np.arange(0, 120, 1 / fs)
    d = B.drive_bands(_cols(t, _tones(t, TONES, offset=9.8)), "tones")
    got = np.array(d.raw["x"], dtype=float)
    np.testing.assert_allclose(got, _expected(TONES, fs), rtol=0.015)
    assert d.mean_raw["x"] == pytest.approx(9.8, abs=0.01)
    assert d.resampled is None and d.fs_hz == pytest.approx(fs)
    # the bands tile 0..Nyquist: their mean squares add up to the variance about the mean
    assert np.sum(got ** 2) == pytest.approx(np.var(_tones(t, TONES)), rel=0.01)


def test_white_noise_band_power_is_sigma2_times_width_over_nyquist():
    fs, sigma = 100.0, 0.7
    x = np.random.default_rng(0).normal(0.0, sigma, int(1200 * fs))
    t = np.arange(len(x)) / fs
    got = np.array(B.drive_bands(_cols(t, x), "noise").raw["x"], dtype=float)
    width = np.array([(fs / 2 if hi is None else hi) - lo for lo, hi in B.BANDS])
    # the estimate's spread over 20 seeds (measured): 2.3 % of the RMS in the lowest band (four bins), under
    # 1.3 % in the others; about 3.5 sigma each
    np.testing.assert_allclose(got[0], sigma * np.sqrt(width[0] / (fs / 2)), rtol=0.08)
    np.testing.assert_allclose(got[1:], sigma * np.sqrt(width[1:] / (fs / 2)), rtol=0.03)


@pytest.mark.parametrize("fs, nperseg", [(100.0, 800), (104.26, 834), (100.0, 801)])
def test_a_flat_psd_integrates_to_the_band_width(fs, nperseg):
    """The integration rule alone, on white noise's one-sided density as scipy lays it out (1 at every
    bin, 1/2 at DC and at an even segment's Nyquist bin, which are not doubled): it integrates to
    hi - lo over any band, edge bins taking their fraction (edges on and off the bin centres)."""
    freq = np.arange(nperseg // 2 + 1) * fs / nperseg
    psd = np.ones_like(freq)
    psd[0] = 0.5
    if nperseg % 2 == 0:
        psd[-1] = 0.5
    nyq = fs / 2
    for lo, hi in [(0.0, 0.5), (0.5, 2.0), (2.0, 5.0), (35.0, nyq), (0.3, 0.41), (0.0, 0.06), (0.0, nyq)]:
        assert B.band_power(freq, psd, lo, hi, nyq) == pytest.approx(hi - lo, rel=1e-12)


def test_agrees_with_a_whole_record_periodogram_on_coloured_noise():
    """A second estimator written here: rfft of the whole record, |X_k|^2 summed over the band's bins."""
    fs, n = 100.0, 12000
    rng = np.random.default_rng(3)
    w = rng.normal(0, 1, n + 200)
    x = np.zeros_like(w)
    for k in range(1, len(w)):                   # AR(1): a spectrum falling by 20 dB over 0..Nyquist
        x[k] = 0.9 * x[k - 1] + w[k]
    x = x[200:]
    t = np.arange(n) / fs
    got = np.array(B.drive_bands(_cols(t, x), "ar1").raw["x"], dtype=float)
    X = np.fft.rfft(x - x.mean())
    f = np.fft.rfftfreq(n, 1 / fs)
    power = np.abs(X) ** 2 / n ** 2
    power[1:-1] *= 2                             # one-sided: +-f together (n even: Nyquist bin once)
    want = [np.sqrt(power[(f >= lo) & (f < (fs / 2 + 1 if hi is None else hi))].sum()) for lo, hi in B.BANDS]
    np.testing.assert_allclose(got, want, rtol=0.06)


def test_each_drive_uses_its_own_nyquist():
    fs = 80.0                                    # Nyquist 40: the last band is 35-40 Hz
    t = np.arange(0, 60, 1 / fs)
    tones = [(37.0, 0.3), (3.0, 0.2)]
    d = B.drive_bands(_cols(t, _tones(t, tones)), "80hz")
    assert d.edges(6) == (35.0, 40.0)
    np.testing.assert_allclose(d.raw["x"][6], 0.3 / np.sqrt(2), rtol=0.015)
    fs = 50.0                                    # Nyquist 25: 20-35 is not below it, 35-nyq neither
    t = np.arange(0, 60, 1 / fs)
    d = B.drive_bands(_cols(t, _tones(t, [(22.0, 0.3)])), "50hz")
    assert d.raw["x"][5] is None and d.raw["x"][6] is None and d.edges(5) is None
    assert d.raw["x"][4] == pytest.approx(0.0, abs=1e-3)       # the tone above 20 Hz counted nowhere
    c = B.compare(_cols(np.arange(0, 60, 0.01), np.zeros(6000) + 1.0), _cols(t, _tones(t, [(22.0, 0.3)])))
    assert c.ratio("raw", "x", 6) is None


def test_irregular_sampling_is_resampled_and_regular_enough_is_not():
    rng = np.random.default_rng(5)
    t_all = np.arange(0, 60, 0.01)
    keep = np.ones(len(t_all), bool)
    keep[rng.choice(np.arange(1, len(t_all) - 1), 300, replace=False)] = False    # 5 % of the samples dropped
    t = t_all[keep]
    x = 0.5 * np.sin(2 * np.pi * 7.3 * t)
    d = B.drive_bands(_cols(t, x), "dropped")
    assert d.resampled is not None and d.resampled.rows_out == len(t_all) and d.fs_hz == pytest.approx(100.0)
    assert d.raw["x"][3] == pytest.approx(0.5 / np.sqrt(2), rel=0.02)
    others = np.array([v for i, v in enumerate(d.raw["x"]) if i != 3])
    assert np.all(others < 0.02 * 0.5), others      # taken as uniform, the drops spread the tone over every band
    # jitter under 1 % (the real drive's 1/32768 s quantization): left as recorded, at the mean rate
    tj = np.arange(6000) * 0.0096 + rng.uniform(-0.00004, 0.00004, 6000)
    d = B.drive_bands(_cols(tj, np.sin(2 * np.pi * 7.3 * tj)), "jitter")
    assert d.resampled is None and d.fs_hz == pytest.approx(5999 / (tj[-1] - tj[0]))


def test_too_short_a_drive_is_refused():
    t = np.arange(0, 15, 0.01)
    with pytest.raises(BadInput, match=r"lasts 15 s.*at least 16 s"):
        B.drive_bands(_cols(t, np.zeros_like(t)), "short.parquet")


def test_reference_order_and_residual():
    fs = 100.0
    t = np.arange(0, 60, 1 / fs)
    motion = _tones(t, [(0.3, 1.0), (1.2, 0.4)])
    vib = 0.2 * np.sin(2 * np.pi * 12.0 * t)
    ref = {f"f_ref_{a}": motion for a in "xyz"}
    band = {f"f_band_{a}": np.zeros_like(t) for a in "xyz"}
    true = {f"f_true_{a}": np.zeros_like(t) for a in "xyz"}
    cols = _cols(t, motion + vib, motion + vib, motion + vib)
    assert B.drive_bands({**cols, **ref, **band, **true}).reference == "f_ref"
    assert B.drive_bands({**cols, **band, **true}).reference == "f_band"
    assert B.drive_bands({**cols, **true}).reference == "f_true"
    bare = B.drive_bands(cols)
    assert bare.reference is None and bare.residual["x"] is None
    d = B.drive_bands({**cols, **ref, **band})
    res = np.array(d.residual["y"], dtype=float)
    assert res[4] == pytest.approx(0.2 / np.sqrt(2), rel=0.01)
    assert np.all(np.delete(res, 4) < 1e-3)
    assert d.raw["y"][0] == pytest.approx(1.0 / np.sqrt(2), rel=0.02)


# -- the command ------------------------------------------------------------------------------------
def _save(path, fs, amp_12hz, seconds=20.0, ref="f_ref", jitter=0.0):
    t = np.arange(0, seconds, 1 / fs)
    if jitter:
        t = t + np.random.default_rng(2).uniform(-jitter, jitter, len(t)) / fs
    motion = _tones(t, [(0.3, 1.0)])
    vib = amp_12hz * np.sin(2 * np.pi * 12.0 * t)
    cols = _cols(t, motion + vib, vib, 9.8 + vib)
    cols.update({f"{ref}_{a}": v for a, v in zip("xyz", (motion, np.zeros_like(t), np.full_like(t, 9.8)))})
    Drive(cols, {"source": "recording"}).save(path)
    return path


@pytest.fixture()
def pair(tmp_path):
    return (str(_save(tmp_path / "real.parquet", 104.0, 0.2, jitter=0.015)),
            str(_save(tmp_path / "twin.parquet", 100.0, 0.4, ref="f_band")))


def _run(argv, capsys):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, [ln for ln in err.splitlines() if ln.strip()]


def test_table_names_the_columns_and_each_drives_reference(pair, capsys):
    rc, out, _ = _run(["compare", *pair, "--quiet"], capsys)
    assert rc == 0
    lines = out.splitlines()
    assert "f_ref_*" in lines[0] and lines[0].startswith("A = ") and "real.parquet" in lines[0]
    assert "f_band_*" in lines[1] and lines[1].startswith("B = ") and "twin.parquet" in lines[1]
    assert "ratio = B / A" in out and "Welch" in out
    head = next(ln for ln in lines if ln.startswith("axis"))
    assert head.split() == ["axis", "band", "Hz", "raw", "A", "raw", "B", "B", "/", "A", "resid", "A", "resid",
                            "B", "B", "/", "A"]
    row = next(ln for ln in lines if ln.startswith("y    10-20"))
    # the 12 Hz tone: 0.4 against 0.2, and A's linear interpolation (its jitter) damps 12 Hz a little
    assert float(row.split()[4]) == pytest.approx(2.0, rel=0.04)
    rows = [ln for ln in lines if ln[:1] in "xyz" and ln[1:4] == "   "]
    assert len(rows) == 3 * (len(LABELS) + 1)
    assert len({len(ln) for ln in rows if "mean" not in ln}) == 1       # aligned
    assert "resampled" in lines[0] and "resampled" not in lines[1]      # the 1.5 % jitter is resampled


def test_json_has_a_ratio_per_axis_and_band(pair, capsys):
    rc, out, _ = _run(["compare", *pair, "--json", "--quiet"], capsys)
    assert rc == 0
    r = json.loads(out)
    assert r["ratio_is"] == "B / A" and r["bands"] == LABELS
    assert r["a"]["reference"] == "f_ref_*" and r["b"]["reference"] == "f_band_*"
    for kind in ("raw", "residual"):
        for ax in "xyz":
            assert set(r[kind][ax]) == set(LABELS)
            for lab in LABELS:
                assert set(r[kind][ax][lab]) == {"rms_a", "rms_b", "ratio"}
    cell = r["raw"]["z"]["10-20"]
    assert cell["ratio"] == pytest.approx(cell["rms_b"] / cell["rms_a"])
    assert cell["ratio"] == pytest.approx(2.0, rel=0.04)        # B's tone twice A's (A's interpolation: 2 %)
    assert r["residual"]["x"]["10-20"]["rms_a"] == pytest.approx(0.2 / np.sqrt(2), rel=0.03)
    assert r["a"]["nyquist_hz"] == pytest.approx(52.0, rel=0.01) and r["b"]["nyquist_hz"] == pytest.approx(50.0)
    assert r["a"]["resampled"]["jitter"] > 0.01 and r["b"]["resampled"] is None
    assert r["mean"]["z"]["raw_b"] == pytest.approx(9.8, abs=1e-3)


def test_a_missing_file_is_exit_2_one_line(pair, tmp_path, capsys):
    rc, out, err = _run(["compare", pair[0], str(tmp_path / "nope.parquet")], capsys)
    assert rc == 2 and len(err) == 1 and "nope.parquet" in err[0] and "does not exist" in err[0], err


def test_a_drive_without_raw_columns_is_exit_2_one_line(pair, tmp_path, capsys):
    path = tmp_path / "noraw.parquet"
    t = np.arange(0, 30, 0.01)
    meta = json.dumps({"schema_version": 1, "source": "recording"}).encode()
    pq.write_table(pa.table({"t": t, "v": np.ones_like(t)}).replace_schema_metadata({b"accelcal": meta}), path)
    rc, _, err = _run(["compare", pair[0], str(path)], capsys)
    assert rc == 2 and len(err) == 1 and "noraw.parquet" in err[0] and "a_raw_x" in err[0], err


def test_a_short_drive_is_exit_2_one_line(pair, tmp_path, capsys):
    short = str(_save(tmp_path / "short.parquet", 100.0, 0.1, seconds=10.0))
    rc, _, err = _run(["compare", short, pair[1]], capsys)
    assert rc == 2 and len(err) == 1 and "short.parquet" in err[0] and "16 s" in err[0], err


def test_too_short_a_segment_is_exit_2_one_line(pair, capsys):
    rc, _, err = _run(["compare", *pair, "--segment", "1"], capsys)
    assert rc == 2 and len(err) == 1 and "--segment" in err[0] and "at least 4 s" in err[0], err
    rc, out, _ = _run(["compare", *pair, "--segment", "4", "--json"], capsys)
    assert rc == 0 and json.loads(out)["method"]["segment_s"] == 4.0


@pytest.mark.parametrize("flag, name", [("--plot", "p.png"), ("--rerun", "r.rrd")])
def test_an_existing_output_is_not_replaced_without_force(pair, tmp_path, capsys, flag, name):
    target = tmp_path / name
    target.write_bytes(b"keep me")
    before = {p: hashlib.md5(open(p, "rb").read()).hexdigest() for p in (*pair, str(target))}
    rc, _, err = _run(["compare", *pair, flag, str(target)], capsys)
    assert rc == 2 and len(err) == 1 and flag in err[0] and "--force" in err[0], err
    assert {p: hashlib.md5(open(p, "rb").read()).hexdigest() for p in before} == before


def test_plot_and_rerun_are_written(pair, tmp_path, capsys):
    import matplotlib.image as mpimg
    from accelcal.viewer import read_recording

    png, rrd = tmp_path / "c.png", tmp_path / "c.rrd"
    rc, out, _ = _run(["compare", *pair, "--plot", str(png), "--rerun", str(rrd), "--quiet"], capsys)
    assert rc == 0 and f"wrote PSD overlay: {png}" in out
    img = mpimg.imread(png)
    assert img.shape[0] > 600 and img.shape[1] > 600 and png.stat().st_size > 30_000
    rgb = np.round(img[..., :3] * 255).astype(int).reshape(-1, 3)
    assert len(np.unique(rgb, axis=0)) > 50                 # lines, shading and text, not a blank canvas
    rec = read_recording(rrd)
    for a in "xyz":
        assert {f"/raw/{a}/A", f"/raw/{a}/B", f"/residual/{a}/A", f"/psd/{a}/raw_A", f"/psd/{a}/raw_B",
                f"/bands/{a}/raw"} <= rec.entity_paths
    _, values = rec.column("/raw/y/B", "Scalars:scalars", "time")
    twin = Drive.load(pair[1])
    np.testing.assert_allclose(np.ravel(values), twin["a_raw_y"], atol=1e-12)
    assert rec.timeline == "frequency_mHz"
