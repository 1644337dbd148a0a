"""Issue 27: a truth a calibration study can lean on on rough roads.

1. The dynamic specific force is that of the car's integrated motion: against an oracle of its own
   (the second difference of the ``imu`` site's recorded positions, rotated by the recorded attitude,
   nothing of the simulator's acceleration), within 0.5 % of the signal's RMS per axis at 100 Hz on
   class C and D roads. MuJoCo's explicit ``accelerometer`` was 1.0-5.7 % off there.
2. The encoder wheel spins as a radial tyre rolls, r_eff = R - kappa * deflection (kappa an MJCF key of
   the vehicle): kappa 0.5, the sphere's own rolling, gives the simulator's spin back exactly, and the
   default 0.1 takes most of the load swing out of the encoder's acceleration.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from accelcal.sim.path.scenario import reference_path
from accelcal.sim.vehicle import car
from accelcal.sim.vehicle.truth import compute_truth
from accelcal.sim.vehicle.tyre import radial_spin
from scipy import signal

from accelcal.cli import main

HZ = 1000.0
CAR_XML = Path(car.MODELS_DIR) / "car.xml"


def _world_from_body(q):
    """Rotation matrices of (w, x, y, z) quaternions, written out here from the axis-angle form
    R = I + 2 w [v]x + 2 [v]x^2 (Rodrigues), independent of the simulator's own conversion."""
    w, v = q[:, 0], q[:, 1:]
    vx = np.zeros((len(q), 3, 3))
    vx[:, 0, 1], vx[:, 0, 2], vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    vx[:, 1, 0], vx[:, 2, 0], vx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return np.eye(3) + 2 * w[:, None, None] * vx + 2 * vx @ vx


def _pose_specific_force(tr):
    """f = R^T (p'' - g) at rows 1..N-2 from the site's positions by a central second difference."""
    p = tr.pos
    acc = (p[2:] - 2 * p[1:-1] + p[:-2]) * HZ ** 2
    acc[:, 2] += 9.81
    return np.einsum("nji,nj->ni", _world_from_body(tr.quat[1:-1]), acc)


def _at_100hz(x):
    b, a = signal.butter(4, 40.0, fs=HZ)
    return signal.filtfilt(b, a, x, axis=0)[::10]


@pytest.fixture(scope="module", params=["country-road", "rough"])
def rough_truth(request):
    return compute_truth(reference_path(request.param, seed=0, duration=12.0), "dynamic", physics_hz=HZ)


def test_specific_force_is_that_of_the_motion(rough_truth):
    tr = rough_truth
    fd = _at_100hz(_pose_specific_force(tr))
    f = _at_100hz(tr.f[1:-1])
    # the oracle's own finite-difference error: h^2 / 12 f'''' is below 1e-6 of the signal at 40 Hz and 1 kHz
    core = slice(100, -100)                      # the filter's edges
    err = np.sqrt(np.mean((f - fd)[core] ** 2, axis=0))
    sig = np.std(f[core], axis=0)
    assert np.all(sig > 0.05), sig               # a road that moves every axis
    assert np.all(err < 0.005 * sig), err / sig  # measured 0.002-0.012 %


def test_radial_spin_closed_form():
    r0, sag = 0.31, 0.0184
    d = np.array([0.0, 0.0184, 0.0284, 0.0084])
    dtheta = np.full(4, 0.01)
    # the sphere rolls on R_s - d / 2 with R_s = r0 + sag / 2; the tyre on R - kappa d with R = r0 + kappa sag
    for kappa in (0.0, 0.1, 0.3):
        want = dtheta * (r0 + sag / 2 - d / 2) / (r0 + kappa * sag - kappa * d)
        np.testing.assert_allclose(radial_spin(dtheta, d, r0, sag, kappa), want, rtol=1e-14)
    np.testing.assert_array_equal(radial_spin(dtheta, d, r0, sag, 0.5), dtheta)


def _model_with_kappa(tmp_path, value: str) -> str:
    text = CAR_XML.read_text()
    key = '<numeric name="tyre_rolling_kappa" data="0.1"/>'
    assert key in text
    path = tmp_path / f"car_kappa_{value.replace('-', 'm')}.xml"
    path.write_text(text.replace(key, f'<numeric name="tyre_rolling_kappa" data="{value}"/>'))
    return str(path)


def _savgol_acc(s):
    return signal.savgol_filter(s[::10], 51, 2, deriv=2, delta=0.01, mode="interp")[100:-100]


def test_the_default_kappa_takes_the_load_swing_out_of_the_encoder(tmp_path):
    ref = reference_path("country-road", seed=0, duration=20.0)
    runs = {k: compute_truth(ref, "dynamic", physics_hz=HZ, vehicle=car.VehicleConfig(model=_model_with_kappa(tmp_path, k)))
            for k in ("0.5", "0.1")}
    default = compute_truth(ref, "dynamic", physics_hz=HZ)
    np.testing.assert_array_equal(default.wheel_angle, runs["0.1"].wheel_angle)
    r0 = car.load().params.wheel_radius
    err = {}
    for k, tr in runs.items():
        hub = tr.extra["hub_speed"]
        travel = np.concatenate([[0.0], np.cumsum(0.5 * (hub[1:] + hub[:-1]) / HZ)])
        err[k] = float(np.sqrt(np.mean((_savgol_acc(tr.wheel_angle * r0) - _savgol_acc(travel)) ** 2)))
    assert runs["0.5"].extra["deflection"].std() > 0.002     # the class C road swings the load
    # against the wheel centre's own travel, the encoder's error falls with kappa: measured 0.268 -> 0.098
    assert err["0.1"] < 0.5 * err["0.5"], err


@pytest.mark.parametrize("value", ["-0.1", "1.5", "nan"])
def test_a_bad_kappa_exits_2_naming_the_file_and_key(tmp_path, capsys, value):
    path = _model_with_kappa(tmp_path, value)
    out = tmp_path / "d.parquet"
    rc = main(["drive", "--scenario", "brake", "--vehicle", path, "--out", str(out), "--quiet"])
    err = [x for x in capsys.readouterr()[1].strip().splitlines() if x]
    assert rc == 2 and len(err) == 1, err
    assert path in err[0] and "tyre_rolling_kappa" in err[0]
    assert not out.exists()
