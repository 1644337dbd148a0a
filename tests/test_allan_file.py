"""`accelcal allan FILE`: the Allan analysis of a user's static recording, checked on a recording
made by another tool (allantools' noise generators, not accelcal's sensor model), and the bad
files it must refuse (exit 2, one line naming the file and the field, nothing written)."""
from __future__ import annotations

import json
import math

import allantools.noise
import numpy as np
import pyarrow as pa
import pyarrow.csv as pcsv
import pyarrow.parquet as pq
import pytest

from accelcal.cli import main
from accelcal.sim.sensor import allan

G = 9.80665
D_ONE_SIDED = 120e-6 * G  # white noise, one-sided density (datasheet convention), m/s^2/sqrt(Hz)
K_RW = 6e-6 * G  # random walk, m/s^2/sqrt(s)
FS = 100.0
MAP = "t=time_s,a_raw_x=ax,a_raw_y=ay,a_raw_z=az"


def _recording(hours: float, seed: int = 0) -> dict[str, np.ndarray]:
    """Three axes of allantools white noise (PSD b0 = D^2, one-sided, up to fs/2) plus an
    allantools random walk (one-sided PSD h f^-2, h = K^2 / (2 pi^2): AVAR = (2 pi^2/3) h tau =
    K^2 tau / 3), gravity on z. allantools draws from numpy's global generator: seeded here and
    put back afterwards."""
    n = int(hours * 3600 * FS)
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        axes = [allantools.noise.white(n, b0=D_ONE_SIDED ** 2, fs=FS)
                + allantools.noise.brown(n, b_minus2=K_RW ** 2 / (2 * math.pi ** 2), fs=FS) for _ in range(3)]
    finally:
        np.random.set_state(state)
    axes[2] = axes[2] + G
    return {"time_s": np.arange(n) / FS, "ax": axes[0], "ay": axes[1], "az": axes[2]}


def _write_csv(path, cols: dict) -> None:
    pcsv.write_csv(pa.table(cols), path)


def _analyse(capsys, *argv) -> dict:
    assert main(["allan", *map(str, argv), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _check_recording(res: dict, n_tol: float):
    n_true = D_ONE_SIDED / math.sqrt(2)  # the two-sided N of IEEE 952
    for ax, d in res["axes"].items():
        est, (lo, hi) = d["N"]["estimated"], d["N"]["ci"]
        assert est / n_true == pytest.approx(1.0, abs=n_tol), (ax, est / n_true)
        assert lo <= est <= hi and hi / lo < 1.05, (ax, d["N"])
        k = d["K"]["estimated"]
        assert abs(math.log(k / K_RW)) < math.log(1.5), (ax, k / K_RW)
        assert "theory" not in d["curve"][0] and "configured" not in d["N"]
        assert all(r["ci"][0] <= r["adev"] <= r["ci"][1] for r in d["curve"])


def test_recording_from_another_tool(tmp_path, capsys):
    """1 h at 100 Hz of allantools noise as a CSV with its own column names: N within 10 % of
    the density it was made with (its interval +-2.5 %), K within a factor 1.5; a plot is drawn."""
    csv, png = tmp_path / "static.csv", tmp_path / "allan.png"
    _write_csv(csv, _recording(1.0))
    res = _analyse(capsys, csv, "--map", MAP, "--plot", png)
    assert res["kind"] == "recording" and res["fs_hz"] == pytest.approx(FS)
    assert res["n_samples"] == 360_000 and "curve_max_ratio_error" not in res
    _check_recording(res, 0.10)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_recording_from_another_tool_two_hours(tmp_path, capsys):
    """Done-when: 2 h, N within 10 % of the configured white-noise density (and in its interval)."""
    pq_path = tmp_path / "static.parquet"  # a plain Parquet (no accelcal metadata) takes --map too
    pq.write_table(pa.table(_recording(2.0, seed=1)), pq_path)
    res = _analyse(capsys, pq_path, "--map", MAP)
    _check_recording(res, 0.10)
    with capsys.disabled():
        print("\nN estimated / configured: " + ", ".join(
            f"{ax} {d['N']['estimated'] / (D_ONE_SIDED / math.sqrt(2)):.4f}" for ax, d in res["axes"].items()))


@pytest.mark.slow
def test_nbk_intervals_cover():
    """The N and K intervals of recordings made by allantools cover the values they were made
    with about as often as they claim (95 %): 12 records of 30 min, 36 axes."""
    hits = {"N": [], "K": []}
    for seed in range(12):
        cols = _recording(0.5, seed=10 + seed)
        res, _ = allan.analyze(np.stack([cols["ax"], cols["ay"], cols["az"]], axis=1), FS)
        for d in res["axes"].values():
            for k, true in (("N", D_ONE_SIDED / math.sqrt(2)), ("K", K_RW)):
                lo, hi = d[k]["ci"]
                hits[k].append(lo <= true <= (hi if hi is not None else math.inf))
    assert np.mean(hits["N"]) >= 0.85 and np.mean(hits["K"]) >= 0.85, {k: np.mean(v) for k, v in hits.items()}


def test_drive_file_is_analysed_as_recorded(tmp_path, capsys):
    """A drive file written by `allan --save` gives the same curve as the simulation it holds."""
    drive = tmp_path / "static.parquet"
    sim = _analyse(capsys, "--sensor", "consumer", "--hours", "0.05", "--seed", "3", "--save", drive)
    rec = _analyse(capsys, drive)
    assert rec["kind"] == "drive"
    for ax in "xyz":
        # the same samples; the rate comes back from the time column (1/median step, ~1e-15 off)
        np.testing.assert_allclose([r["adev"] for r in rec["axes"][ax]["curve"]],
                                   [r["adev"] for r in sim["axes"][ax]["curve"]], rtol=1e-9)
        assert rec["axes"][ax]["N"]["estimated"] == pytest.approx(sim["axes"][ax]["N"]["estimated"], rel=1e-9)
    # the saved drive carries the part's temperature reading beside the die's, as a drive does
    from accelcal.core.drive import Drive

    d = Drive.load(drive)
    assert "temp_true" in d.columns and not np.array_equal(d["temp"], d["temp_true"])
    assert abs(np.mean(d["temp"] - d["temp_true"])) < 20.0


def _refused(tmp_path, capsys, path, *extra) -> str:
    png = tmp_path / "never.png"
    rc = main(["allan", str(path), *extra, "--plot", str(png)])
    err = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert rc == 2 and len(err) == 1, err
    assert not png.exists()
    return err[0]


def test_bad_recordings_are_refused(tmp_path, capsys):
    cols = _recording(60 / 3600)  # one minute
    short = {k: v[:2000] for k, v in cols.items()}  # 20 s: too short for 30 clusters of tau = 1 s
    _write_csv(tmp_path / "short.csv", short)
    msg = _refused(tmp_path, capsys, tmp_path / "short.csv", "--map", MAP)
    assert "short.csv" in msg and "column 't'" in msg and "30 s" in msg

    gap = {k: np.delete(v, np.arange(3000, 3020)) for k, v in cols.items()}  # 0.2 s of samples lost
    _write_csv(tmp_path / "gap.csv", gap)
    msg = _refused(tmp_path, capsys, tmp_path / "gap.csv", "--map", MAP)
    assert "gap.csv" in msg and "column 't'" in msg and "not uniform" in msg and "row 3000" in msg

    nan = dict(cols)
    nan["ay"] = cols["ay"].copy()
    nan["ay"][1234] = np.nan
    _write_csv(tmp_path / "nan.csv", nan)
    msg = _refused(tmp_path, capsys, tmp_path / "nan.csv", "--map", MAP)
    assert "nan.csv" in msg and "a_raw_y" in msg and "1234" in msg

    _write_csv(tmp_path / "ok.csv", cols)
    msg = _refused(tmp_path, capsys, tmp_path / "ok.csv")  # no --map: its columns are not named a_raw_*
    assert "ok.csv" in msg and "--map" in msg
    msg = _refused(tmp_path, capsys, tmp_path / "ok.csv", "--map", MAP, "--sensor", "consumer")
    assert "--sensor" in msg
    msg = _refused(tmp_path, capsys, tmp_path / "missing.csv")
    assert "missing.csv" in msg and "does not exist" in msg
