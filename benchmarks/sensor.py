"""Benchmark: throughput of the full MEMS accelerometer model.

1 h of 1 kHz truth (3.6 M input samples x 3 axes) -> 100 Hz output with every term on (the
`paper` preset, which has all noise and deterministic terms, plus vibration switched on).
Prints exactly one JSON object with ``--json``. Timings are single-threaded (BLAS/OpenMP pinned
to one thread before numpy loads) and reported with baselines measured in the same run, since
the machine may be shared: ``ratio_to_copy`` is the model's time over one copy of the input
array (memory-bandwidth floor) and ``ratio_to_ideal`` over the ideal preset (sampling only).
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from accelcal.sim.sensor import chain as sensor  # noqa: E402

from accelcal.sim.sensor import spec as sensor_spec

from accelcal.sim.sensor import spec_file

from accelcal.sim.sensor import unit as sensor_unit

from accelcal.sim.sensor import thermal


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    fs_in = 1000.0
    n = int(args.hours * 3600 * fs_in)
    rng = np.random.default_rng(0)
    t = np.arange(n) / fs_in
    f = np.empty((n, 3))
    f[:, 0] = 1.5 * np.sin(2 * np.pi * 0.05 * t) + 0.05 * rng.standard_normal(n)
    f[:, 1] = 0.5 * np.sin(2 * np.pi * 0.03 * t)
    f[:, 2] = sensor_spec.G0
    temp = thermal.warmup_profile(t, 15.0, 35.0, 600.0)

    full = spec_file.load_spec("paper", {"vibration.enabled": True})
    unit = sensor_unit.draw_unit(full, np.random.default_rng(1))
    ideal = sensor_unit.draw_unit(spec_file.load_spec("ideal"), np.random.default_rng(1))
    sensor.simulate(unit, f[:20_000], temp[:20_000], fs_in, np.random.default_rng(2))  # warm caches

    t_full = _best(lambda: sensor.simulate(unit, f, temp, fs_in, np.random.default_rng(2)), args.repeat)
    t_ideal = _best(lambda: sensor.simulate(ideal, f, temp, fs_in, np.random.default_rng(2)), args.repeat)
    t_copy = _best(lambda: f.copy(), args.repeat)

    # Error-feedback quantization (the residual-carrying mode): closed form (cumsum/round/diff) vs the per-sample loop.
    m = n // 10
    qspec = spec_file.load_spec("paper", {"output.saturation": False})
    lsb = qspec.quantization.lsb_mg * sensor_spec.G0 * 1e-3
    y = np.random.default_rng(3).normal(size=(3, m)) * 50.0 * lsb
    t_q = _best(lambda: sensor.quantize(y, lsb, "error-feedback"), args.repeat)
    k = min(m, 50_000)

    def loop():  # the textbook error-feedback loop, q_k = round(x_k + e_{k-1})
        res = np.zeros(3)
        q = np.empty((3, k))
        for j in range(k):
            v = y[:, j] / lsb + res
            q[:, j] = np.round(v)
            res = v - q[:, j]
        return q * lsb

    assert np.allclose(loop(), sensor.quantize(y[:, :k], lsb, "error-feedback"), atol=1e-9 * lsb)

    t_loop = _best(loop, 1) * (m / k)

    result = {
        "input_samples_per_s": n / t_full,
        "seconds_per_hour_of_drive": t_full / args.hours,
        "input_samples": n,
        "output_samples": n // 10,
        "model_s": t_full,
        "baseline_copy_s": t_copy,
        "ratio_to_copy": t_full / t_copy,
        "ideal_s": t_ideal,
        "ratio_to_ideal": t_full / t_ideal,
        "goal_input_samples_per_s": 1e7,
        "meets_goal": n / t_full >= 1e7,
        "quantization_closed_form_s": t_q,
        "quantization_loop_s_extrapolated": t_loop,
        "quantization_speedup": t_loop / t_q,
        "threads": 1,
        "preset": "paper + vibration (all terms on)",
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, v in result.items():
            print(f"{key:34s} {v:.4g}" if isinstance(v, float) else f"{key:34s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
