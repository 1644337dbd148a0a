"""The sweep machinery with the closed-form synthetic evaluator: backends agree cell for cell,
failures are recorded, a SIGKILLed sweep resumes to exactly the uninterrupted result, the report
is computed from the store."""
from __future__ import annotations

import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest

from accelcal.cli import main
from accelcal.evaluate.stress import comparable, expand, read_records, run_sweep, spec_from_mapping, summary, write_report
from accelcal.evaluate.stress.report import table

ROOT = Path(__file__).resolve().parent.parent


def make_spec(**kw):
    d = {"scenarios": ["brake", "slalom"], "sensors": ["automotive", "consumer"], "seeds": 2,
         "trainers": ["lm", "linear"], "evaluator": "synthetic", "axes": ["x", "y"],
         "vary": [{"key": "noise.density_ug", "values": [50.0, 500.0]}]}
    d.update(kw)
    return spec_from_mapping(d)


def by_cell(out):
    recs = read_records(Path(out) / "results.jsonl")
    assert len({r["cell"] for r in recs}) == len(recs), "a cell is stored twice"
    return {r["cell"]: comparable(r) for r in recs}


def test_serial_parallel_and_inline_agree_cell_for_cell(tmp_path):
    spec = make_spec()
    ids = {c.id for c in expand(spec)}
    run_sweep(spec, tmp_path / "serial", workers=1, backend="local", log=None)
    run_sweep(spec, tmp_path / "par", workers=2, backend="local", log=None)
    run_sweep(spec, tmp_path / "inline", backend="inline", log=None)
    a, b, c = (by_cell(tmp_path / n) for n in ("serial", "par", "inline"))
    assert set(a) == ids and a == b == c
    assert all(r["status"] == "ok" and len(r["rows"]) == 2 for r in a.values())
    # the --json summary is identical too (rows in expansion order, not completion order)
    strip = lambda s: [{k: v for k, v in r.items() if k != "seconds"} for r in s["rows"]]
    assert strip(summary(tmp_path / "serial")) == strip(summary(tmp_path / "par"))


def test_failures_are_recorded_and_do_not_stop_the_sweep(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text('scenarios = ["brake", "slalom"]\nsensors = ["automotive"]\nseeds = 2\ntrainers = ["lm"]\n'
                 'evaluator = "synthetic"\n[evaluator_options]\nfail_scenarios = ["slalom"]\n')
    out = tmp_path / "o"
    assert main(["stress", str(p), "--out", str(out), "--workers", "2", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert set(res) >= {"cells", "finished", "failed", "rows"}
    assert (res["cells"], res["finished"], res["failed"]) == (4, 4, 2)
    assert {r["scenario"] for r in res["rows"]} == {"brake"}
    assert set(res["rows"][0]) == {"scenario", "sensor", "seed", "trainer", "protocol", "axis", "rmse",
                                   "raw_rmse", "reduction_pct", "seconds"}
    recs = read_records(out / "results.jsonl")
    failed = [r for r in recs if r["status"] == "failed"]
    assert len(failed) == 2 and all("RuntimeError: synthetic failure for slalom" in r["error"] for r in failed)
    assert all(r["rows"] == [] for r in failed)
    md = (out / "summary.md").read_text()
    # issue 16: the default protocol is cross-drive and the groups are per axis (0 seeds scored, 2/2 failed)
    assert md.count("synthetic failure for slalom") == 2 and \
        "| slalom | `automotive` | cross-drive | x | - | - | - | - | - | 0 | 0 | 0 | 2/2 |" in md


def test_report_table_matches_an_independent_aggregation(tmp_path):
    spec = make_spec()
    out = tmp_path / "o"
    run_sweep(spec, out, backend="inline", log=None)
    paths = write_report(out)
    for p in paths["plots"]:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [Path(p).name for p in paths["plots"]] == ["heatmap.png", "degradation_noise.density_ug.png"]
    meta = json.loads((out / "sweep.json").read_text())
    recs = read_records(out / "results.jsonl")
    trainers, rows = table(meta, recs)
    # issue 16: one group per axis, statistics over the repeats (seeds): mean, sd, 95 % CI, win rates
    assert len(rows) == 2 * 2 * 3 * 2   # scenarios x (2 presets x (base + 2 values)) x 1 protocol x axes
    def shown(r):   # a preset's own cell is shown at its configured value (issue 18: "automotive" hid it)
        return f"{r['sensor']}[noise.density_ug=" if not r["params"] else r["label"]

    for row in rows:
        per = {}
        for t in trainers:
            vals = {r["seed"]: x["rmse"] for r in recs
                    if r["scenario"] == row["scenario"] and r["trainer"] == t
                    and (row["sensor"] == shown(r) or (not r["params"] and row["sensor"].startswith(shown(r))
                                                       and row["sensor"].endswith(" (preset)]")))
                    for x in r["rows"] if x["axis"] == row["axis"]}
            assert len(vals) == 2   # seeds
            per[t] = [vals[s] for s in sorted(vals)]
            got = row[t]["rmse"]
            assert got["n"] == 2 and got["mean"] == pytest.approx(statistics.mean(per[t]))
            assert got["std"] == pytest.approx(statistics.stdev(per[t]))
            assert got["ci95"] == pytest.approx(12.7062047 * statistics.stdev(per[t]) / 2 ** 0.5)   # t_{0.975, 1}
        wins = sum(a < b for a, b in zip(per["lm"], per["linear"]))
        assert row["wins"]["linear"]["wins"] == wins and row["wins"]["linear"]["n"] == 2
    # the synthetic model degrades with noise density: the curve must go up
    s = summary(out)
    lo = statistics.median(r["rmse"] for r in s["rows"] if r["sensor"].endswith("=50]"))
    hi = statistics.median(r["rmse"] for r in s["rows"] if r["sensor"].endswith("=500]"))
    assert hi > lo


def _spec_file(tmp_path, sleep_s):
    p = tmp_path / "kill.toml"
    p.write_text('scenarios = ["brake", "slalom"]\nsensors = ["automotive", "consumer"]\nseeds = 3\n'
                 'trainers = ["lm", "linear"]\nevaluator = "synthetic"\n'
                 f'[evaluator_options]\nsleep_s = {sleep_s}\n')
    return p


def test_sigkill_mid_run_then_resume_gives_every_cell_once(tmp_path):
    p = _spec_file(tmp_path, 0.15)
    out, ref = tmp_path / "killed", tmp_path / "ref"
    spec_ids = {c.id for c in expand(spec_from_mapping(
        {"scenarios": ["brake", "slalom"], "sensors": ["automotive", "consumer"], "seeds": 3,
         "trainers": ["lm", "linear"], "evaluator": "synthetic", "evaluator_options": {"sleep_s": 0.15}}))}
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with open(tmp_path / "stderr.txt", "wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "accelcal.cli", "stress", str(p), "--out", str(out),
                                 "--workers", "2"], stdout=subprocess.DEVNULL, stderr=err, env=env,
                                start_new_session=True)
        results = out / "results.jsonl"
        deadline = time.monotonic() + 120
        try:
            while time.monotonic() < deadline:
                if results.exists() and results.read_bytes().count(b"\n") >= 4:
                    break
                if proc.poll() is not None:
                    break
                time.sleep(0.01)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)   # the sweep and its workers, as a crash would
            proc.wait()
    done_before = len(read_records(out / "results.jsonl"))
    assert proc.returncode == -signal.SIGKILL, (tmp_path / "stderr.txt").read_text()
    assert 4 <= done_before < len(spec_ids), "the kill did not land mid-run"
    # `--resume --out DIR` alone continues the folder's own sweep (spec read back from sweep.json)
    assert main(["stress", "--out", str(out), "--workers", "2", "--resume"]) == 0
    assert main(["stress", str(p), "--out", str(ref), "--backend", "inline"]) == 0   # uninterrupted reference
    got, want = by_cell(out), by_cell(ref)
    assert set(got) == spec_ids and got == want
    # resuming a finished sweep runs nothing and changes nothing
    before = (out / "results.jsonl").read_bytes()
    assert main(["stress", str(p), "--out", str(out), "--resume"]) == 0
    assert (out / "results.jsonl").read_bytes() == before


@pytest.mark.ray
def test_ray_backend_matches_local(tmp_path):
    ray = pytest.importorskip("ray")
    spec = make_spec(seeds=1, vary=[])
    run_sweep(spec, tmp_path / "local", workers=2, backend="local", log=None)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run_sweep(spec, tmp_path / "ray", workers=2, backend="ray", log=None)
    finally:
        ray.shutdown()
    a, b = by_cell(tmp_path / "local"), by_cell(tmp_path / "ray")
    assert len(a) == 2 * 2 * 1 * 2 and a == b


FORTY = {"scenarios": ["brake", "slalom"], "sensors": ["automotive", "consumer"], "seeds": 5,
         "trainers": ["lm", "linear"], "evaluator": "synthetic"}   # 2 x 2 x 5 x 2 = 40 cells


def test_piped_progress_is_one_line_per_ten_cells(tmp_path, capsys):
    """Issue 18: a piped sweep prints done/total, elapsed, ETA and the current worst once per 10 cells
    (it used to print one line per cell); --quiet prints nothing."""
    p = tmp_path / "forty.toml"
    p.write_text("\n".join(f"{k} = {json.dumps(v)}" for k, v in FORTY.items()) + "\n")
    assert main(["stress", str(p), "--out", str(tmp_path / "o"), "--backend", "inline"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    cells = [ln for ln in err if ln.startswith("stress: cells ")]
    assert [ln.split(",")[0] for ln in cells] == [f"stress: cells {k}/40" for k in (10, 20, 30, 40)]
    assert all("ETA" in ln and "elapsed" in ln and "worst" in ln for ln in cells)
    assert len(err) <= 40 // 10 + 1, err   # + one line when the drives are built
    assert main(["stress", str(p), "--out", str(tmp_path / "q"), "--backend", "inline", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def test_terminal_progress_is_a_bar_with_eta(tmp_path):
    import io

    from accelcal.evaluate.stress.progress import resolve_mode

    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert resolve_mode("auto", Tty()) == "bar" and resolve_mode("auto", io.StringIO()) == "lines"
    stream, lines = Tty(), []
    run_sweep(spec_from_mapping(FORTY), tmp_path / "o", backend="inline", log=lines.append, progress="auto",
              progress_stream=stream)
    text = stream.getvalue()
    assert "stress cells" in text and "40/40" in text and "<" in text and "worst" in text   # elapsed<ETA
    assert not any(ln.startswith("stress: cells") for ln in lines)


def test_a_presets_own_cell_is_labelled_with_its_value_and_sorted_among_the_swept_ones(tmp_path):
    from accelcal.evaluate.stress.report import key_label, table

    spec = spec_from_mapping({"scenarios": ["brake"], "sensors": ["automotive"], "seeds": 1, "trainers": ["lm"],
                              "evaluator": "synthetic",
                              "vary": [{"key": "noise.density_ug", "values": [50.0, 150.0, 300.0]}]})
    run_sweep(spec, tmp_path / "s", backend="inline", log=None)
    meta = json.loads((tmp_path / "s" / "sweep.json").read_text())
    _, rows = table(meta, read_records(tmp_path / "s" / "results.jsonl"))
    # automotive's configured density is 80 ug/rtHz (sim/sensor/presets/automotive.toml): between 50 and 150
    assert [r["sensor"] for r in rows] == ["automotive[noise.density_ug=50]", "automotive[noise.density_ug=80 (preset)]",
                                           "automotive[noise.density_ug=150]", "automotive[noise.density_ug=300]"]
    assert key_label("noise.density_ug") == "white-noise density per axis [ug/rtHz] (noise.density_ug)"
