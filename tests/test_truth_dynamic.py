"""Dynamic truth: the simulated car against closed forms and its own pose, tracking, failure on
impossible paths, no control-rate artifacts."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from accelcal.core.errors import BadInput
from accelcal.core.vocab import AXES
from accelcal.sim import pipeline
from accelcal.sim.path import manoeuvres
from accelcal.sim.vehicle import truth
from accelcal.sim.vehicle import car as vehicle

G = truth.GRAVITY


@pytest.fixture(scope="module")
def car():
    return vehicle.load()


def _rotation(quat):
    """R(q) per row, world-from-sensor, of (w, x, y, z) quaternions: (N, 3, 3)."""
    w, x, y, z = quat.T
    r = [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
    return np.moveaxis(np.array(r), -1, 0)


def _world(quat, vec):
    """R(q) v: rotate sensor-frame vectors to the world frame."""
    return np.einsum("nij,nj->ni", _rotation(quat), vec)


def test_rest_reads_plus_g_after_settling(car):
    tr = truth.compute_truth(manoeuvres.build("static", 5.0, {}, 0), "dynamic", vehicle=car)
    assert np.abs(tr.f - [0.0, 0.0, G]).max() < 1e-3
    assert np.abs(tr.w).max() < 1e-3
    assert tr.tracking["lateral_rms"] < 1e-6 and tr.tracking["speed_rms"] < 1e-6


def test_skidpad_lateral_force_and_yaw_rate(car):
    """Horizontal specific force towards the centre = omega^2 * distance(site, centre) within 3 %
    (ISO 8855 lateral acceleration is horizontal: the sensor frame is rolled by the suspension)."""
    R, v = 40.0, 12.0
    ref = manoeuvres.build("skidpad", 20.0, {"radius": R, "speed": v}, 0)
    tr = truth.compute_truth(ref, "dynamic", vehicle=car)
    steady = tr.t > 8.0
    fw = _world(tr.quat[steady], tr.f[steady])
    centre = np.array([0.0, R])
    to_centre = centre - tr.pos[steady, :2]
    dist = np.hypot(to_centre[:, 0], to_centre[:, 1])
    a_in = (fw[:, 0] * to_centre[:, 0] + fw[:, 1] * to_centre[:, 1]) / dist
    omega = v / R
    assert a_in.mean() == pytest.approx(omega ** 2 * dist.mean(), rel=0.03)
    assert tr.w[steady, 2].mean() == pytest.approx(omega, rel=0.01)
    assert fw[:, 2].mean() == pytest.approx(G, rel=1e-3)
    assert tr.tracking["lateral_rms"] < 0.3


def test_brake_decel_and_pitch(car):
    """Steady braking: commanded deceleration within 2 %; nose-down pitch (+ about y, left)
    close to the closed form theta = m a h / (k L^2) (load transfer m a h / L through springs k
    at both axles, Gillespie ch. 9)."""
    decel = 6.0
    ref = manoeuvres.build("brake", None, {"decel": decel}, 0)
    tr = truth.compute_truth(ref, "dynamic", vehicle=car)
    ev = {e["kind"]: e["t"] for e in ref.meta["events"]}
    steady = (tr.t > ev["brake_steady"] + 1.0) & (tr.t < ev["brake_release"] - 0.2)
    assert steady.sum() > 500
    # horizontal deceleration of the imu (world frame, along the path = x)
    aw = _world(tr.quat[steady], tr.a_kin[steady])
    assert -aw[:, 0].mean() == pytest.approx(decel, rel=0.02)
    assert -tr.a_kin[steady, 0].mean() == pytest.approx(decel, rel=0.02)
    p = car.params
    expected = p.mass * decel * p.cg_height / (p.spring_k * p.wheelbase ** 2)
    pitch = tr.extra["pitch"][steady].mean()
    assert pitch > 0
    assert pitch == pytest.approx(expected, rel=0.25)
    cruise = tr.t < ev["brake_start"] - 0.2
    assert abs(tr.extra["pitch"][cruise].mean()) < 0.1 * expected
    assert tr.v[-1] < 0.05


def test_lane_change_tracking(car):
    ref = manoeuvres.build("lane-change", 30.0, {}, 0)
    tr = truth.compute_truth(ref, "dynamic", vehicle=car)
    assert tr.tracking["lateral_rms"] < 0.3
    assert tr.tracking["speed_rms"] < 0.3
    # the drive really changes lanes: the car moves a lane width sideways
    assert np.ptp(tr.pos[:, 1]) > 3.5
    assert np.abs(tr.extra["roll"]).max() > 1e-3      # and the body rolls doing it


def test_impossible_path_fails_with_a_clear_message(car):
    ref = manoeuvres.build("skidpad", 8.0, {"radius": 15.0, "speed": 20.0}, 0)  # 2.7 g on mu = 1
    with pytest.raises(truth.TrackingError, match="exceeds the bound") as exc:
        truth.compute_truth(ref, "dynamic", vehicle=car)
    assert isinstance(exc.value, BadInput)


def test_dynamic_reruns_are_bit_identical(car):
    ref = manoeuvres.build("slalom", 6.0, {}, 0)
    a = truth.compute_truth(ref, "dynamic", vehicle=car)
    b = truth.compute_truth(ref, "dynamic", vehicle=car)
    for k in truth.Truth.ARRAYS:
        assert np.array_equal(getattr(a, k), getattr(b, k))


@pytest.mark.slow
def test_highway_env_lane_change_tracking(car):
    """A highway-env drive with scripted lane changes (highway-fast: LANE_LEFT/RIGHT, hard braking)."""
    from accelcal.sim.path import scenario

    ref = scenario.reference_path("highway-fast", seed=0)
    assert any(e["kind"] == "lane_change" for e in ref.meta["events"])
    tr = truth.compute_truth(ref, "dynamic", vehicle=car)
    assert tr.tracking["lateral_rms"] < 0.3
    assert tr.tracking["speed_rms"] < 0.3
    assert np.ptp(tr.pos[:, 1]) > 3.0


# -- no controller artifacts ------------------------------------------------------

def _rms_above(f: np.ndarray, fs: float, cut: float = 20.0) -> np.ndarray:
    """RMS per column of ``f`` above ``cut`` Hz: 4th-order Butterworth high-pass run forward and
    backward (zero phase, scipy's odd-extension padding at the ends), whole record."""
    sos = signal.butter(4, cut, "highpass", fs=fs, output="sos")
    return np.sqrt(np.mean(signal.sosfiltfilt(sos, f, axis=0) ** 2, axis=0))


def _update_phase_ratio(tr) -> np.ndarray:
    """Per axis: the largest over the k = physics_hz / control_hz phases of the update cycle of
    mean |f(j+1) - f(j)|, over the median phase. Commands held between updates put nearly all
    of the change into one phase (the update); continuous commands spread it evenly (about 1)."""
    k = int(round(tr.physics_hz / tr.tracking["control_hz"]))
    d = np.abs(np.diff(tr.f, axis=0))
    d = d[: len(d) // k * k].reshape(-1, k, 3).mean(axis=0)
    return d.max(axis=0) / np.median(d, axis=0)


def test_slalom_truth_has_no_control_rate_steps(car):
    """15 s of slalom (steering and wheel torques in constant use). Held commands gave, per axis
    (x, y, z): update-phase ratio 2.67 / 1.45 / 1.75 and RMS above 20 Hz at the 100 Hz output
    2.7 / 11.4 / 4.0 mm/s^2; the ramp gives 1.01 / 1.00 / 1.00 and 0.15 / 0.69 / 0.20 mm/s^2."""
    ref = manoeuvres.build("slalom", 15.0, {"lead_in": 2.0}, 0)
    tr = truth.compute_truth(ref, "dynamic", vehicle=car)
    assert tr.tracking["control_hz"] == truth.DEFAULT_CONTROL_HZ and tr.physics_hz == 1000.0
    assert np.all(_update_phase_ratio(tr) < 1.2)
    out = tr.f[9::10]            # instants of a 100 Hz output (block ends, as the drive samples)
    assert np.all(_rms_above(out, 100.0) < 1e-3)


def test_highway_truth_is_quiet_above_20_hz():
    """Issue 15 'done when': a 60 s highway drive's dynamic truth at the 100 Hz output, vibration
    off (the ideal sensor), carries < 1e-3 m/s^2 RMS above 20 Hz on every axis (held commands:
    x 4.3e-3; the ramp: 0.53 / 0.08 / 0.11 e-3, most of x from the first second's start)."""
    from dataclasses import replace

    from accelcal.sim.path import road

    from accelcal.sim.path import scenario

    spec = scenario.load_scenario("highway")
    assert not spec.road.is_flat      # the shipped highway has grades and a class A surface: smooth it here,
    flat = scenario.reference_path(replace(spec, road=road.RoadSpec()), duration=60, seed=0)
    assert "surface" not in flat.meta  # so that what is left above 20 Hz is the controller's
    d = pipeline.generate_drive(flat, truth="dynamic", seed=0, sensor="ideal")
    f = np.stack([d[f"f_true_{a}"] for a in AXES], axis=1)
    assert len(f) >= 5999 and d.meta["odr_hz"] == 100.0
    assert np.all(_rms_above(f, d.meta["odr_hz"]) < 1e-3)


# -- dynamic truth against the pose -----------------------------------------------

def _sensor_frame(quat, vec):
    """R(q)^T v: world vectors into the sensor frame."""
    return np.einsum("nji,nj->ni", _rotation(quat), vec)


def _force_from_pose(pos, quat, h):
    """Specific force the pose implies: R^T (d^2 p / dt^2 + g up), central differences."""
    acc = (pos[2:] - 2.0 * pos[1:-1] + pos[:-2]) / h ** 2
    return _sensor_frame(quat[1:-1], acc + [0.0, 0.0, G])


POSE_CASES = {"slalom": (10.0, {"lead_in": 2.0}), "brake": (None, {"decel": 6.0})}


@pytest.mark.parametrize("kind", list(POSE_CASES))
def test_dynamic_truth_agrees_with_the_pose(car, kind):
    """The accelerometer truth against the stored site position (differentiated twice) and
    quaternion, at the physics rate, on manoeuvres with real acceleration (slalom: up to
    7 m/s^2 lateral, 0.14 rad of yaw; brake: 6 m/s^2, 0.04 rad of pitch, the stop). Measured
    residual: RMS <= 1.2e-3, max 3.3e-3 m/s^2. It is the integrator's: the accelerometer reads
    mj_forward's acceleration at step j, while the positions advance with the velocity update
    that is implicit in the damping (at the centre of mass the two differ by up to 6e-4 m/s^2
    RMS here); the central difference's own error h^2/12 a'''' is < 3e-5. The bounds (2.5e-3
    RMS, 1e-2 max) are 2-3x that, and well below what an error between the two gives: a 1 ms
    shift 1e-2 RMS (slalom y, brake x), a transposed rotation 0.8 m/s^2 max (brake, pitch) to
    1.9 m/s^2 (slalom, yaw), a sign 2 |f|."""
    dur, params = POSE_CASES[kind]
    tr = truth.compute_truth(manoeuvres.build(kind, dur, params, 0), "dynamic", vehicle=car)
    resid = _force_from_pose(tr.pos, tr.quat, 1.0 / tr.physics_hz) - tr.f[1:-1]
    assert np.all(np.sqrt(np.mean(resid ** 2, axis=0)) < 2.5e-3)
    assert np.abs(resid).max() < 1e-2
    # the check has teeth: the manoeuvre moves the sensor frame
    assert np.abs(tr.f[:, :2]).max() > 5.0


def test_drive_pose_columns_agree_with_f_true():
    """The same at the drive's 100 Hz columns (x, y, z, qw..qz against f_true_*). The
    second difference over h = 10 ms averages the acceleration over a +-10 ms triangle: on the
    slalom its error h^2/12 a'''' reaches 2.7e-3 m/s^2 (measured RMS 1.2e-3, max 9.3e-3, at
    the path's end), hence 5e-3 RMS and 2e-2 max; a swapped column or a transposed rotation
    gives m/s^2, a one-sample shift 0.1 m/s^2. (Commands held between updates failed it too:
    6.6e-3 RMS on y, their steps make the instantaneous f_true differ from its local average.)"""
    d = pipeline.generate_drive(manoeuvres.build("slalom", 10.0, {"lead_in": 2.0}, 0), truth="dynamic",
                                sensor="ideal", seed=0)
    pos = np.stack([d[a] for a in AXES], axis=1)
    quat = np.stack([d[c] for c in ("qw", "qx", "qy", "qz")], axis=1)
    f = np.stack([d[f"f_true_{a}"] for a in AXES], axis=1)
    resid = _force_from_pose(pos, quat, 1.0 / d.meta["odr_hz"]) - f[1:-1]
    assert np.all(np.sqrt(np.mean(resid ** 2, axis=0)) < 5e-3)
    assert np.abs(resid).max() < 2e-2
