"""A closed-form drive for tests, benchmarks and screenshots (no simulator needed).

The ego drives a circle of radius R with a speed that swings around ``speed``:
v(t) = v0 + dv sin(2 pi t / T). Circular motion with a varying speed (any mechanics
textbook): heading psi = (1/R) int v dt, position (R sin psi, R (1 - cos psi)), tangential
acceleration dv/dt along the sensor's x, normal acceleration v^2 / R to the left (+y), so the
specific force in the sensor frame is (dv/dt, v^2/R, g) and the angular rate (0, 0, v/R).
The raw sensor adds a bias with a temperature slope, scale, a small misalignment and white
noise drawn from a generator seeded with ``seed``.
The road is three concentric lanes; two traffic vehicles drive the neighbouring lanes.
"""
from __future__ import annotations

import numpy as np

from accelcal.core.drive import Drive
from accelcal.core.units import G0

G = G0  # standard gravity g_n, m/s^2 (accelcal.core.units: 3rd CGPM 1901, ISO 80000-3)


def circle_drive(duration: float = 20.0, rate_hz: float = 100.0, *, radius: float = 50.0, speed: float = 10.0,
                 swing: float = 3.0, period: float = 15.0, seed: int = 0, noise: float = 0.02,
                 lane_width: float = 3.5) -> Drive:
    rng = np.random.default_rng(seed)
    n = int(round(duration * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    k = 2 * np.pi / period
    v = speed + swing * np.sin(k * t)
    dv = swing * k * np.cos(k * t)
    psi = (speed * t + swing / k * (1 - np.cos(k * t))) / radius
    w = v / radius
    x, y, z = radius * np.sin(psi), radius * (1 - np.cos(psi)), np.full(n, 0.6)
    f_true = np.column_stack([dv, v**2 / radius, np.full(n, G)])
    a_kin = f_true - np.array([0.0, 0.0, G])
    m = np.array([[1.02, 0.01, -0.005], [0.0, 0.98, 0.008], [0.003, 0.0, 1.01]])
    temp = 25.0 + 10.0 * (1 - np.exp(-t / 60.0))
    bias = np.array([0.15, -0.08, 0.2]) + np.outer(temp - 25.0, [0.004, -0.003, 0.005])
    a_raw = f_true @ m.T + bias + noise * rng.standard_normal((n, 3))
    wheel_r = 0.3
    dist = speed * t + swing / k * (1 - np.cos(k * t))
    counts = np.floor(dist / (2 * np.pi * wheel_r) * 200).astype(np.int64)
    cols = {"t": t}
    for i, a in enumerate("xyz"):
        cols[f"f_true_{a}"] = f_true[:, i]
        cols[f"a_kin_{a}"] = a_kin[:, i]
        cols[f"a_raw_{a}"] = a_raw[:, i]
    cols.update(w_true_x=np.zeros(n), w_true_y=np.zeros(n), w_true_z=w,
                x=x, y=y, z=z, qw=np.cos(psi / 2), qx=np.zeros(n), qy=np.zeros(n), qz=np.sin(psi / 2),
                v=v, enc_counts=counts, a_enc=dv + 0.05 * rng.standard_normal(n), temp=temp,
                steer=np.full(n, np.arctan(2.7 / radius)))
    ring = np.linspace(0, 2 * np.pi, 181)
    lanes = [{"id": f"lane_{k}", "points": np.column_stack([r * np.sin(ring), radius - r * np.cos(ring)]).tolist()}
             for k, r in enumerate((radius - 1.5 * lane_width, radius - 0.5 * lane_width,
                                    radius + 0.5 * lane_width, radius + 1.5 * lane_width))]
    t_tr = t[:: max(1, int(rate_hz // 10))]  # traffic at 10 Hz, as a highway-env frame rate would give
    vehicles = []
    for vid, (r, lead) in enumerate(((radius - lane_width, 0.3), (radius + lane_width, -0.2)), start=1):
        ph = (speed / r) * t_tr + lead
        vehicles.append({"id": vid, "length": 4.8, "width": 1.9,
                         "x": (r * np.sin(ph)).tolist(), "y": (radius - r * np.cos(ph)).tolist(),
                         "heading": ph.tolist()})
    meta = {"schema_version": 1, "source": "sim", "scenario": "synthetic-circle", "seed": seed,
            "vehicle": {"length": 4.5, "width": 1.8, "height": 1.4},
            "road": {"lanes": lanes}, "traffic": {"t": t_tr.tolist(), "vehicles": vehicles},
            "events": [{"t": float(duration / 2), "kind": "lane_change", "vehicle": 1}]}
    return Drive(cols, meta)
