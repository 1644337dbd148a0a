"""Allan deviation: the estimator against allantools (an independent implementation), the N/B/K
read-off against closed forms, each noise term's theoretical curve against its generator, the
whole configured model against a simulated unit, and the unit against the drive pipeline's."""
from __future__ import annotations

import json
import math

import allantools
import allantools.ci
import numpy as np
import pytest
from allantools.noise_kasdin import Noise
from scipy import signal

from accelcal.cli import main
from accelcal.core.drive import SIM_REQUIRED, Drive
from accelcal.sim import seeds
from accelcal.sim.sensor import allan
from accelcal.sim.sensor import noise
from accelcal.sim.sensor import chain as sensor
from accelcal.sim.pipeline import generate_drive
from accelcal.sim.sensor.spec import G0
from accelcal.sim.sensor.spec_file import load_spec
from accelcal.sim.sensor.unit import unit_for


def _oracle_fit(y: np.ndarray, fs: float) -> allan.NBKFit:
    """The same N/B/K fit on an Allan curve computed by allantools (the oracle)."""
    m = allan.default_m(len(y))
    taus, ad, _, ns = allantools.oadev(y, rate=fs, data_type="freq", taus=m / fs)
    ours = allan.overlapping_adev(y, fs, np.round(taus * fs).astype(int))
    return allan.fit_nbk(allan.AllanCurve(tau=taus, adev=ad, m=ours.m, edf=ours.edf, n=len(y)))


def test_overlapping_adev_matches_allantools():
    rng = np.random.default_rng(0)
    y = 3.0 + noise.white(np.array([1e-3]), 50_000, 100.0, rng)[0] + noise.random_walk(np.array([1e-4]), 50_000,
                                                                                          100.0, rng)[0]
    curve = allan.overlapping_adev(y, 100.0)
    taus, ad, _, _ = allantools.oadev(y, rate=100.0, data_type="freq", taus=curve.tau)
    np.testing.assert_allclose(taus, curve.tau)
    np.testing.assert_allclose(curve.adev, ad, rtol=1e-9)


def test_white_noise_adev_closed_form():
    n2 = 2e-3  # two-sided density: sigma(tau) = N / sqrt(tau)
    y = noise.white(np.array([n2]), 400_000, 100.0, np.random.default_rng(1))[0]
    c = allan.overlapping_adev(y, 100.0)
    sel = c.tau <= 100
    np.testing.assert_allclose(c.adev[sel] * np.sqrt(c.tau[sel]), n2, rtol=0.08)


def _kasdin_adev(b: int, h: float, tau: np.ndarray) -> np.ndarray:
    """allantools' closed-form ADEV of power-law FM noise with one-sided frequency PSD
    ``h f^(b+2)`` (its Kasdin-noise coefficient table), independent of this package's constants."""
    tau0 = 1.0
    a = b + 2.0
    n = Noise(b=b, qd=h / (2.0 * (2.0 * math.pi) ** a * tau0 ** (a - 1.0)))
    assert n.frequency_psd_from_qd(tau0) == pytest.approx(h)
    return np.array([n.adev(tau0, t) for t in tau])


def test_fit_recovers_exact_model():
    """The reference curve comes from allantools' coefficients (white FM 1/2, flicker FM 2 ln 2,
    random-walk FM 2 pi^2/3) with the one-sided PSDs of N, B, K: h0 = 2 N^2 (two-sided N^2),
    h-1 = B^2/pi (two-sided B^2 / (2 pi f)), h-2 = K^2 / (2 pi^2). A wrong flicker constant in the
    fit (0.664 changed to 0.5) misses B by a third."""
    tau = np.geomspace(0.1, 2000, 60)
    N, B, K = 5e-4, 2e-4, 3e-5
    adev = np.sqrt(_kasdin_adev(-2, 2 * N ** 2, tau) ** 2 + _kasdin_adev(-3, B ** 2 / math.pi, tau) ** 2
                   + _kasdin_adev(-4, K ** 2 / (2 * math.pi ** 2), tau) ** 2)
    curve = allan.AllanCurve(tau=tau, adev=adev, m=np.round(tau * 100).astype(int), edf=np.full(60, 100.0),
                             n=1_000_000)
    fit = allan.fit_nbk(curve)
    assert (fit.N, fit.B, fit.K) == pytest.approx((N, B, K), rel=1e-6)
    assert fit.rms_log_residual < 1e-6 and fit.r2_log > 0.999999
    # the classic read-offs use the same definitions: N at tau = 1 s, B = floor/0.664, K at tau = 3 s
    s = fit.slope
    assert s["N"] == pytest.approx(N, rel=0.1) and s["B"] == pytest.approx(B, rel=0.6)


def test_flicker_theory_reads_off_its_b():
    """The 1/f generator's own exact curve (a sum of its poles, no 0.664 in it) sits at IEEE 952's
    0.664 B inside its band, and the read-off there returns B (the fit's constant is checked
    against the generator, not against itself)."""
    fl = noise.FlickerDesign(0.5, 5000.0, 2, 100.0)
    m = np.unique(np.round(np.geomspace(1000, 50_000, 30))).astype(np.int64)  # 10 .. 500 s
    avar = fl.avar(1.0, m)
    np.testing.assert_allclose(np.sqrt(avar), math.sqrt(2 * math.log(2) / math.pi), rtol=0.006)
    curve = allan.AllanCurve(tau=m / 100.0, adev=np.sqrt(avar), m=m, edf=np.full(len(m), 1e4), n=10_000_000)
    assert allan.fit_nbk(curve, tau_min=10.0).B == pytest.approx(1.0, rel=0.01)


def test_flicker_starts_stationary():
    """The pole states start in their stationary distribution: the first sample's variance over
    many independent rows is the process variance (a zero start gives a tiny fraction of it)."""
    fl = noise.FlickerDesign(0.5, 5000.0, 2, 100.0)
    x = fl.generate(np.ones(4000), 8, np.random.default_rng(5))
    stationary = float(fl.pole_variances().sum())
    assert np.var(x[:, 0]) == pytest.approx(stationary, rel=0.1)
    assert np.var(x[:, -1]) == pytest.approx(stationary, rel=0.1)


# -- each term's theory against its generator ---------------------------------------------------
def _z_scores(y: np.ndarray, fs: float, theory, m: np.ndarray) -> np.ndarray:
    """|estimate / theory - 1| in units of the estimate's relative standard error
    ``1/sqrt(2 edf)`` per cluster size (EDF of the theory's own noise type, :func:`allan.edf_mix`).
    Neighbouring taus share most of their data, so one unlucky stretch moves many points at once:
    each must stay within 4 standard errors, not a fraction of them within the 95 % interval."""
    c = allan.overlapping_adev(y, fs, m)
    t = theory(c.m)
    edf = allan.edf_mix({"x": t}, c.m, len(y))
    return np.abs(c.adev / np.sqrt(t) - 1.0) * np.sqrt(2.0 * edf)


def _curve_z(rows: list[dict]) -> float:
    """The largest :func:`_z_scores`-style deviation of an analysis' per-tau rows (>= 30 clusters)."""
    return max(abs(r["ratio"] - 1.0) * math.sqrt(2.0 * r["edf"]) for r in rows
               if r["clusters"] >= allan.MIN_CLUSTERS)


def test_gauss_markov_theory_matches_generator_and_ieee_form():
    fs, sigma, tc = 10.0, 2e-3, 3.0
    m = np.unique(np.round(np.geomspace(1, 2000, 25))).astype(np.int64)
    # the discrete exact curve tends to IEEE 952's continuous form with q_c^2 = 2 sigma^2 / T_c
    big = m[m >= 200]
    np.testing.assert_allclose(noise.avar_gauss_markov(sigma, tc, big, fs),
                               noise.avar_gauss_markov_continuous(sigma, tc, big / fs), rtol=0.02)
    assert noise.avar_gauss_markov(sigma, tc, np.array([1]), fs)[0] == pytest.approx(
        sigma ** 2 * (1 - math.exp(-1 / (fs * tc))), rel=1e-9)  # half the mean square first difference
    y = noise.gauss_markov(np.array([sigma]), np.array([tc]), 200_000, fs, np.random.default_rng(2))[0]
    assert _z_scores(y, fs, lambda mm: noise.avar_gauss_markov(sigma, tc, mm, fs), m).max() < 4


def test_flicker_theory_matches_generator():
    fs = 10.0
    fl = noise.FlickerDesign(0.5, 5000.0, 2, fs)
    m = np.unique(np.round(np.geomspace(1, 5000, 25))).astype(np.int64)
    y = fl.generate(np.array([1e-3]), 200_000, np.random.default_rng(3))[0]
    assert _z_scores(y, fs, lambda mm: fl.avar(1e-3, mm), m).max() < 4


def test_random_walk_and_filtered_white_theory():
    fs = 100.0
    rng = np.random.default_rng(4)
    m = np.unique(np.round(np.geomspace(1, 20_000, 30))).astype(np.int64)
    rw = noise.random_walk(np.array([1e-3]), 200_000, fs, rng)[0]
    assert _z_scores(rw, fs, lambda mm: noise.avar_random_walk(1e-3, mm, fs), m).max() < 4
    # white through a 2nd-order 25 Hz Butterworth at 100 Hz: exact from the impulse response;
    # the unfiltered N^2/tau is 30 % high at tau = 10 ms
    sos = signal.butter(2, 25.0, fs=fs, output="sos")
    h = signal.sosfilt(sos, np.r_[1.0, np.zeros(400)])
    chain = noise.impulse_autocorr(h)
    y = signal.sosfilt(sos, noise.white(np.array([1e-3]), 400_000, fs, rng)[0])
    short = np.arange(1, 11)
    c = allan.overlapping_adev(y, fs, short)
    np.testing.assert_allclose(c.adev ** 2, noise.avar_white(1e-3, short, fs, chain), rtol=0.025)  # ~4 sd
    assert c.adev[0] ** 2 < 0.8 * noise.avar_white(1e-3, short, fs)[0]


@pytest.mark.parametrize("mode", ["round", "error-feedback"])
def test_quantization_theory(mode):
    """Rounding a signal whose noise spans many codes adds white error LSB^2/12 (white-like ADEV,
    not IEEE 952's 3 Q^2/tau^2); error feedback makes it the first difference of a white
    residual, which IS 3 Q^2/tau^2 with Q = LSB / (fs sqrt 12)."""
    fs, lsb = 100.0, 1e-3
    x = 0.37 * lsb + noise.white(np.full(3, 5 * lsb / math.sqrt(fs)), 200_000, fs, np.random.default_rng(6))
    err = (sensor.quantize(x, lsb, mode) - x)[0]
    m = np.unique(np.round(np.geomspace(1, 5000, 20))).astype(np.int64)
    c = allan.overlapping_adev(err, fs, m)
    theory = noise.avar_quantization(lsb, c.m, fs, mode)
    np.testing.assert_allclose(c.adev[:4] ** 2, theory[:4], rtol=0.03)
    assert _z_scores(err, fs, lambda mm: noise.avar_quantization(lsb, mm, fs, mode), m).max() < 4


def test_edf_and_interval_match_allantools():
    n = 10_000
    m = np.array([2, 5, 20, 100, 1000])
    table = allan.edf_table(m, n)
    for col, alpha in enumerate((2, 0, -1, -2)):  # white PM, white FM, flicker FM, RW FM
        ref = [allantools.ci.edf_simple(n + 1, mm, alpha) for mm in m]
        np.testing.assert_allclose(table[:, col], ref, rtol=1e-9)
    lo, hi = allan.confidence_interval(np.array([2.0]), np.array([17.0]), 0.9)
    ref = allantools.ci.confidence_interval(2.0, 17.0, ci=0.9)
    assert (lo[0], hi[0]) == pytest.approx(ref, rel=1e-9)


def test_interval_coverage_white():
    """The chi-square interval with the white-FM EDF covers the true ADEV 95 % of the time."""
    rng = np.random.default_rng(7)
    m = np.array([1, 4, 16, 64, 200])
    hits = []
    for _ in range(300):
        y = rng.standard_normal(2000)
        c = allan.overlapping_adev(y, 1.0, m)
        lo, hi = allan.confidence_interval(c.adev, allan.edf_mix({"w": 1.0 / c.m}, c.m, len(y)))
        hits.append((np.sqrt(1.0 / c.m) >= lo) & (np.sqrt(1.0 / c.m) <= hi))
    cover = np.mean(hits, axis=0)
    assert np.all(cover >= 0.90) and np.all(cover <= 0.99), cover


# -- a simulated unit against its whole configured model ---------------------------------------
def test_unit_is_the_drive_unit(capsys):
    """`allan --unit-seed 5` analyses the unit `drive` builds from unit_seed 5: every realized
    array equal; the turn-on bias is per power-up, equal only for the same power cycle."""
    assert main(["allan", "--sensor", "consumer", "--hours", "0.02", "--gyro-hours", "0.02", "--unit-seed", "5",
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    realized = res["unit"]
    assert res["seeds"] == seeds.record(5, "static", 0, res["power_up"])
    direct = unit_for(load_spec("consumer", {"vibration.enabled": False}), 5, res["power_up"]).to_dict()["realized"]
    drive = generate_drive("static", sensor="consumer", unit_seed=5, seed=1, duration=1.0)
    again = generate_drive("static", sensor="consumer", unit_seed=5, seed=1, duration=1.0,
                           power_up=res["power_up"])
    other = drive.meta["sensor"]["realized"]
    assert drive.meta["power_up"] != res["power_up"]
    for k, v in realized.items():
        assert np.array_equal(v, direct[k]), k
        assert np.array_equal(v, again.meta["sensor"]["realized"][k]), k
        if k == "turn_on":
            assert not np.array_equal(v, other[k])
        elif k not in ("vib_psd", "order_amp"):  # vibration is off at rest
            assert np.array_equal(v, other[k]), k


def test_whole_model_short():
    """30 min consumer: the theory of every configured term (filter included) matches the
    estimate to 1 % where the estimate is sharp and within 4 standard errors everywhere; without
    the low-pass in the white term the shortest taus would miss by ~13 %."""
    unit, out, fs, _ = allan.static_series("consumer", 0.5, seed=4)
    res, an = allan.analyze(out.a_raw, fs, unit, intervals=False)
    for ax, d in res["axes"].items():
        rows = [r for r in d["curve"] if r["clusters"] >= allan.MIN_CLUSTERS]
        sharp = [r["ratio"] for r in rows if r["clusters"] >= 20_000]
        assert len(sharp) >= 5 and max(abs(r - 1) for r in sharp) < 0.01, (ax, sharp)
        assert _curve_z(d["curve"]) < 4, ax
        assert d["curve_max_ratio_error"] == pytest.approx(
            max(abs(r["ratio"] - 1) for r in rows), rel=1e-12)
        assert d["rounding"]["gain_bound"] < 1e-6  # 1.2 LSB of noise at the register
    assert res["curve_max_ratio_error"] == max(d["curve_max_ratio_error"] for d in res["axes"].values())
    c = an["x"].curve
    unfiltered = noise.avar_white(float(unit.n2[0]), c.m[:1], fs)[0] + an["x"].theory["quantization"][0]
    assert c.adev[0] < 0.9 * math.sqrt(unfiltered)


def test_gauss_markov_counts_in_the_configured_side():
    """A unit whose only noise is Gauss-Markov: the theory follows the estimate and the
    configured N/B/K (the read-off of the theory) are not empty, as they were when GM was left out."""
    ov = {"noise.enabled": False, "flicker.enabled": False, "random_walk.enabled": False,
          "quantization.enabled": False}
    unit, out, fs, _ = allan.static_series("paper", 0.5, seed=2, overrides=ov)
    res, _ = allan.analyze(out.a_raw, fs, unit, intervals=False)
    for d in res["axes"].values():
        assert _curve_z(d["curve"]) < 4
        assert d["N"]["nominal"] is None and d["B"]["nominal"] is None
        assert any(d[k]["configured"] for k in "NBK"), d  # GM reads off as some mix of B and K
        assert set(d["theory_terms"]) == {"gauss_markov"}


def _check(res: dict, n_tol: float, b_tol: float, k_tol: float):
    """N and B within +-tol of the configured value; K within a factor (1 + k_tol) either way
    (for k_tol = 0.25: 0.8 .. 1.25)."""
    for ax, d in res["axes"].items():
        assert d["N"]["ratio"] == pytest.approx(1.0, abs=n_tol), (ax, "N", d["N"])
        if d["B"]["configured"] is not None:
            assert d["B"]["ratio"] == pytest.approx(1.0, abs=b_tol), (ax, "B", d["B"])
        if d["K"]["configured"] is not None:
            assert abs(math.log(d["K"]["ratio"])) <= math.log1p(k_tol), (ax, "K", d["K"])


@pytest.mark.parametrize("sensor_name", ["consumer", "automotive"])
def test_static_readoff_short(sensor_name):
    """Fast variant: 30 min. B within 25 % of the read-off of the configured model (over 36
    consumer axes at 30 min its ratio has sd 0.08, and the 95 % interval is +-16 %), and within
    30 % of the spec's own B (the band-limited generator reads ~5 % high); K within a factor 2.
    A wrong density, a missing term, a sqrt(2) slip or a wrong flicker constant still fails."""
    unit, out, fs, _ = allan.static_series(sensor_name, 0.5, seed=11)
    res, _ = allan.analyze(out.a_raw, fs, unit, intervals=False)
    _check(res, 0.10, 0.25, 1.0)
    for ax, d in res["axes"].items():
        assert d["B"]["estimated"] / d["B"]["nominal"] == pytest.approx(1.0, abs=0.30), (ax, d["B"])
    fit = _oracle_fit(out.a_raw[:, 0], fs)
    assert fit.N == pytest.approx(res["axes"]["x"]["N"]["estimated"], rel=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("sensor_name", ["consumer", "automotive"])
def test_static_readoff_two_hours(sensor_name):
    """Done-when: 2 h static, N within 10 %, B and K within 25 %, also with allantools' curve."""
    unit, out, fs, _ = allan.static_series(sensor_name, 2.0, seed=0)
    res, _ = allan.analyze(out.a_raw, fs, unit)
    for ax, d in res["axes"].items():
        assert d["K"]["ratio"] == pytest.approx(1.0, abs=0.25), (ax, d["K"])
    _check(res, 0.10, 0.25, 0.25)
    for i, ax in enumerate("xyz"):
        fit = _oracle_fit(out.a_raw[:, i], fs)
        conf = res["axes"][ax]
        assert fit.N / conf["N"]["configured"] == pytest.approx(1.0, abs=0.10)
        assert fit.B / conf["B"]["configured"] == pytest.approx(1.0, abs=0.25)
        assert fit.K / conf["K"]["configured"] == pytest.approx(1.0, abs=0.25)


@pytest.mark.slow
def test_nbk_intervals_cover_the_configured_model():
    """Over 12 consumer units at rest for 30 min (36 axes), the 95 % intervals of N, B and K
    cover the read-off of the configured model about as often as they claim."""
    hits = {k: [] for k in "NBK"}
    for seed in range(12):
        unit, out, fs, _ = allan.static_series("consumer", 0.5, seed=100 + seed)
        res, _ = allan.analyze(out.a_raw, fs, unit)
        for d in res["axes"].values():
            for k in "NBK":
                lo, hi = d[k]["ci"]
                hits[k].append(lo <= d[k]["configured"] <= (hi if hi is not None else math.inf))
    assert all(np.mean(v) >= 0.85 for v in hits.values()), {k: np.mean(v) for k, v in hits.items()}


@pytest.mark.slow
@pytest.mark.parametrize("sensor_name", ["consumer", "paper"])
def test_two_hour_curve_against_theory(sensor_name, capsys):
    """The 2 h curve against the whole configured model. Reported: ``curve_max_ratio_error``
    (max over taus with >= 30 clusters). Asserted: the theory matches to 5 % wherever the
    estimate rests on >= 1000 clusters, and (consumer, whose noise spans > 1 LSB at the register)
    within 4 standard errors at every tau; paper's x/y noise is 0.37 LSB, where rounding is no
    longer additive (``rounding.gain_bound`` 0.13, -4 %/+2 % seen). At 30 clusters the estimate's own relative error is
    1/sqrt(2 (K - 1)) = 13 % (IEEE 952, C.1), so the 10 % done-when is met or missed by chance."""
    assert main(["allan", "--sensor", sensor_name, "--hours", "2", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    with capsys.disabled():
        print(f"\n{sensor_name}: curve_max_ratio_error {res['curve_max_ratio_error']:.3f} per axis "
              + ", ".join(f"{ax} {d['curve_max_ratio_error']:.3f}" for ax, d in res["axes"].items()))
    for ax, d in res["axes"].items():
        dense = [abs(r["ratio"] - 1) for r in d["curve"] if r["clusters"] >= 1000]
        assert max(dense) <= 0.05, (ax, max(dense))
        if sensor_name == "consumer":
            assert _curve_z(d["curve"]) < 4, ax


def test_wrong_noise_is_detected():
    """The read-off is not a tautology: the estimate follows what was simulated, not the spec."""
    unit, out, fs, _ = allan.static_series("automotive", 0.2, seed=3, overrides={"noise.density_ug": 160.0})
    res, _ = allan.analyze(out.a_raw, fs, intervals=False)
    spec_n = 80e-6 * 9.80665 / math.sqrt(2)
    assert all(d["N"]["estimated"] / spec_n == pytest.approx(2.0, rel=0.1) for d in res["axes"].values())


def test_cli_allan_json_save_plot(tmp_path, capsys):
    drive_path, png = tmp_path / "static.parquet", tmp_path / "allan.png"
    rc = main(["allan", "--sensor", "automotive", "--hours", "0.1", "--seed", "2", "--json",
               "--save", str(drive_path), "--plot", str(png)])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res["axes"]) == {"x", "y", "z"}
    for d in res["axes"].values():
        for k in "NBK":
            assert {"configured", "estimated"} <= set(d[k])
        assert {"tau", "m", "clusters", "adev", "ci", "theory", "ratio"} <= set(d["curve"][0])
        assert d["curve_max_ratio_error"] is not None
    assert set(res["units"]) >= {"N", "B", "K"}
    drive = Drive.load(drive_path)
    assert all(c in drive.columns for c in SIM_REQUIRED)
    assert drive.meta["sensor"]["spec"]["name"] == "automotive"
    assert drive.meta["seeds"] == res["seeds"]
    assert np.all(drive["f_true_z"] == 9.80665) and np.all(drive["v"] == 0)
    np.testing.assert_allclose(drive["f_band_z"], G0, rtol=1e-12)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the saved series reproduces the analysis (same estimator, same data)
    c = allan.overlapping_adev(drive["a_raw_x"], 100.0)
    assert allan.fit_nbk(c).N == pytest.approx(res["axes"]["x"]["N"]["estimated"], rel=1e-9)
    assert main(["allan", "--sensor", "automotive", "--hours", "-1"]) == 2
    assert main(["allan", "--sensor", "no-such-sensor"]) == 2
    assert main(["allan", "--power-up", "-3", "--hours", "0.01"]) == 2


def test_rounded_noise_autocovariance_matches_a_monte_carlo_of_the_quantizer():
    # an independent oracle: low-passed Gaussian noise rounded by numpy, at levels where the additive
    # model (white LSB^2/12 beside the input) is 20 % off at lag 0 depending on the offset
    from scipy import signal as sps

    from accelcal.sim.sensor.noise import autocov_rounded

    rng = np.random.default_rng(1)
    b, a = sps.butter(2, 0.25)
    z = sps.lfilter(b, a, rng.standard_normal(400_000))[500:]
    z /= z.std()
    rho = np.array([np.mean(z[:len(z) - k] * z[k:]) for k in range(6)])
    for s, mu in ((0.37, 0.1), (0.37, 0.45), (1.2, 0.2)):
        y = np.round(mu + s * z)
        emp = np.array([np.mean((y[:len(y) - k] - y.mean()) * (y[k:] - y.mean())) for k in range(6)])
        np.testing.assert_allclose(autocov_rounded(s, mu, rho), emp, rtol=0.02, atol=2e-3)
    # a few codes of noise: the additive model is the limit
    additive = 1.2 ** 2 * rho + np.r_[1 / 12, np.zeros(5)]
    np.testing.assert_allclose(autocov_rounded(1.2, 0.2, rho), additive, rtol=1e-3)


def test_paper_preset_short_tau_theory_follows_where_the_output_sits_in_the_code_grid():
    # the paper preset's 12-bit ADC sees 0.37 LSB of noise: the additive rounding model was 3.8 %
    # low on x (seed 0) at taus with >= 3 600 clusters, where the estimate scatters < 1 %
    from accelcal.sim.sensor import allan

    rec = allan.static_seeds(0, None, None)
    unit, out, _, _ = allan.static_series("paper", 0.3, 0, rec["unit_seed"], power_up=rec["power_up"])
    r, _ = allan.analyze(out.a_raw, out.fs_out, unit, intervals=False)
    for ax in "xy":
        short = [c["ratio"] for c in r["axes"][ax]["curve"] if c["tau"] <= 0.3]
        assert max(abs(x - 1) for x in short) < 0.015, (ax, short)


def test_exact_rounding_is_only_used_where_the_noise_spans_few_codes():
    # the tactical preset's noise spans ~25 000 codes of its word: the exact series would sum over all
    # of them (it hung `accelcal allan --sensor tactical`); there the additive model is exact anyway
    from accelcal.sim.sensor import allan

    rec = allan.static_seeds(0, None, None)
    for sensor, few in (("tactical", False), ("paper", True)):
        unit, out, _, _ = allan.static_series(sensor, 0.02, 0, rec["unit_seed"], power_up=rec["power_up"])
        pos = allan.code_positions(out.a_raw, unit, out.fs_out)
        assert all((len(p) > 0) == few for p in pos[:2]), (sensor, [len(p) for p in pos])
