"""Kinematic truth: closed forms, an independent rigid-body oracle, the full car, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest

from accelcal.core.errors import BadInput
from accelcal.sim.path import manoeuvres
from accelcal.sim.path import spline
from accelcal.sim.vehicle import truth
from accelcal.sim.vehicle import car as vehicle
from accelcal.sim.path.reference import ReferencePath

G = truth.GRAVITY


@pytest.fixture(scope="module")
def car():
    return vehicle.load()


@pytest.mark.parametrize("heading", [0.0, 1.234])
def test_rest_reads_plus_g_up(car, heading):
    ref = manoeuvres.build("static", 5.0, {"heading": heading}, 0)
    tr = truth.compute_truth(ref, "kinematic", vehicle=car)
    assert np.abs(tr.f - [0.0, 0.0, G]).max() < 1e-6
    assert np.abs(tr.w).max() < 1e-12
    assert np.abs(tr.a_kin).max() < 1e-6
    assert np.abs(tr.v).max() < 1e-12
    assert len(tr.t) == 5001 and tr.t[1] == pytest.approx(1e-3)


def _site_centripetal(lever, radius, speed, direction):
    """Closed form for the imu on a skidpad: specific force = omega^2 * (centre - site), body frame."""
    omega = speed / radius
    centre = np.array([0.0, direction * radius])
    return omega ** 2 * (centre - np.asarray(lever[:2]))


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_skidpad_lateral_force_and_yaw_rate(car, direction):
    R, v = 40.0, 12.0
    ref = manoeuvres.build("skidpad", 20.0, {"radius": R, "speed": v, "direction": direction}, 0)
    tr = truth.compute_truth(ref, "kinematic", vehicle=car)
    expect = _site_centripetal(car.config.lever_arm, R, v, direction)
    mean = tr.f.mean(axis=0)
    assert mean[1] == pytest.approx(expect[1], rel=5e-3)       # the 0.5 %
    assert mean[1] == pytest.approx(expect[1], rel=1e-5)       # what a C2 fit at 100 Hz achieves
    assert mean[0] == pytest.approx(expect[0], rel=1e-3)
    assert mean[2] == pytest.approx(G, abs=1e-9)
    assert np.abs(tr.w[:, 2] - direction * v / R).max() < 1e-6  # yaw rate = v / R
    # without the lever arm the imu sees exactly v^2 / R
    centred = vehicle.load(vehicle.VehicleConfig(lever_arm=(0.0, 0.0, 0.0)))
    tc = truth.compute_truth(ref, "kinematic", vehicle=centred)
    assert tc.f[:, 1].mean() == pytest.approx(direction * v * v / R, rel=1e-5)


def _rigid_body_oracle(ref, lever, hz):
    """Independent rigid-body kinematics (Groves eq. 2.165 + lever arm), numpy only."""
    spl = spline.fit(ref)
    s = spl.sample(spline.physics_times(spl.duration, hz))
    ax, ay = s.body_acceleration()
    r = np.asarray(lever)
    om = s.yaw_rate
    al = s.yaw_acc
    # a_site = a_O + alpha x r + omega x (omega x r), omega = (0, 0, om), in body axes
    fx = ax - al * r[1] - om ** 2 * r[0]
    fy = ay + al * r[0] - om ** 2 * r[1]
    fz = np.full_like(fx, G)
    return np.stack([fx, fy, fz], axis=1), np.stack([0 * om, 0 * om, om], axis=1)


@pytest.mark.parametrize("kind", ["slalom", "accel-brake"])
def test_matches_independent_rigid_body_oracle(car, kind):
    ref = manoeuvres.build(kind, 30.0, {}, 0)
    tr = truth.compute_truth(ref, "kinematic", vehicle=car)
    f, w = _rigid_body_oracle(ref, car.config.lever_arm, 1000.0)
    assert np.abs(tr.f - f).max() < 1e-9
    assert np.abs(tr.w - w).max() < 1e-12
    assert np.abs(tr.a_kin - (f - [0, 0, G])).max() < 1e-9


def test_replay_copies_equal_the_full_car(car):
    """mj_inverse on the full car (free joint prescribed, other joints at rest) gives the same imu."""
    import mujoco

    ref = manoeuvres.build("slalom", 10.0, {}, 0)
    tr = truth.compute_truth(ref, "kinematic", vehicle=car)
    spl = spline.fit(ref)
    m = car.model
    d = mujoco.MjData(m)
    sl = car.sensor_slices
    for i in (0, 3333, 7777, 9999):
        s = spl.sample(np.array([tr.t[i]]))
        d.qpos[:] = m.qpos0
        d.qpos[0:3] = (s.pos[0, 0], s.pos[0, 1], car.params.cg_height)
        d.qpos[3:7] = (math.cos(s.yaw[0] / 2), 0, 0, math.sin(s.yaw[0] / 2))
        d.qvel[:] = 0
        d.qvel[0:2] = s.vel[0]
        d.qvel[5] = s.yaw_rate[0]
        d.qacc[:] = 0
        d.qacc[0:2] = s.acc[0]
        d.qacc[5] = s.yaw_acc[0]
        mujoco.mj_inverse(m, d)
        assert np.abs(d.sensordata[sl["imu_acc"]] - tr.f[i]).max() < 1e-9
        assert np.abs(d.sensordata[sl["imu_gyro"]] - tr.w[i]).max() < 1e-12
        assert np.abs(d.sensordata[sl["imu_pos"]] - tr.pos[i]).max() < 1e-9
        assert np.abs(d.sensordata[sl["imu_quat"]] - tr.quat[i]).max() < 1e-12


def test_sideslip_is_included(car):
    """A car moving sideways (crab, heading fixed) feels its acceleration on the y axis."""
    t = np.arange(0, 10.0, 0.01)
    y = 0.5 * 1.5 * t ** 2          # 1.5 m/s^2 northwards, heading east
    ref = ReferencePath(t, np.zeros_like(t), y, np.zeros_like(t), 1.5 * t, {}).validate()
    tr = truth.compute_truth(ref, "kinematic", vehicle=vehicle.load(vehicle.VehicleConfig(lever_arm=(0, 0, 0))))
    assert np.abs(tr.f[:, 1] - 1.5).max() < 1e-9
    assert np.abs(tr.f[:, 0]).max() < 1e-9


def test_brake_decel_and_wheel_angle(car):
    ref = manoeuvres.build("brake", None, {}, 0)
    tr = truth.compute_truth(ref, "kinematic", vehicle=car)
    ev = {e["kind"]: e["t"] for e in ref.meta["events"]}
    steady = (tr.t > ev["brake_steady"] + 0.1) & (tr.t < ev["brake_release"] - 0.1)
    assert tr.a_kin[steady, 0].mean() == pytest.approx(-6.0, rel=1e-4)
    cruise = tr.t < ev["brake_start"] - 0.1
    r = car.params.wheel_radius
    assert np.abs(tr.wheel_angle[cruise] - 25.0 * tr.t[cruise] / r).max() < 1e-6
    dist = ref.x[-1] - ref.x[0]
    assert tr.wheel_angle[-1] * r == pytest.approx(dist, rel=1e-5)
    assert tr.v[-1] == pytest.approx(0.0, abs=1e-3)


def test_reruns_are_bit_identical(car):
    ref = manoeuvres.build("slalom", 8.0, {}, 0)
    a = truth.compute_truth(ref, "kinematic", vehicle=car)
    b = truth.compute_truth(ref, "kinematic", vehicle=car)
    for k in truth.Truth.ARRAYS:
        assert np.array_equal(getattr(a, k), getattr(b, k))


def test_coarse_paths_are_smoothed_not_interpolated():
    t = np.arange(0, 10, 1 / 15)
    x = 20.0 * t + 0.05 * np.sin(37 * t)   # jittery 15 Hz samples
    ref = ReferencePath(t, x, np.zeros_like(t), np.zeros_like(t), np.full_like(t, 20.0), {})
    spl = spline.fit(ref)
    assert spl.method == "smooth"
    forced = spline.fit(ref, method="interpolate")
    s, f = spl.sample(t), forced.sample(t)
    assert np.abs(s.acc[:, 0]).std() < np.abs(f.acc[:, 0]).std() / 5


def _path(**changes):
    t = np.arange(0, 5, 0.01)
    base = dict(t=t, x=10 * t, y=np.zeros_like(t), heading=np.zeros_like(t), speed=np.full_like(t, 10.0))
    base.update(changes)
    return ReferencePath(base["t"], base["x"], base["y"], base["heading"], base["speed"], {})


@pytest.mark.parametrize("bad, match", [
    (lambda p: _path(x=np.where(np.arange(len(p.t)) == 50, np.nan, p.x)), "non-finite"),
    (lambda p: _path(x=p.x + np.where(p.t > 2, 30.0, 0.0)), "jumps"),
    (lambda p: _path(t=np.where(np.arange(len(p.t)) == 10, p.t[8], p.t)), "not strictly increasing"),
    (lambda p: _path(heading=np.where(p.t > 2, 2 * np.pi, 0.0)), "unwrapped"),
])
def test_bad_reference_paths_are_bad_input(bad, match):
    with pytest.raises(BadInput, match=match):
        truth.compute_truth(bad(_path()), "kinematic")


def test_bad_mode_and_rate_are_bad_input():
    ref = _path()
    with pytest.raises(BadInput, match="truth mode"):
        truth.compute_truth(ref, "magic")
    with pytest.raises(BadInput, match="physics rate"):
        truth.compute_truth(ref, "kinematic", physics_hz=float("nan"))


def test_unknown_manoeuvre_and_parameter_are_bad_input():
    with pytest.raises(BadInput, match="unknown manoeuvre"):
        manoeuvres.build("drift", None, {}, 0)
    with pytest.raises(BadInput, match="unknown parameter"):
        manoeuvres.build("skidpad", None, {"radus": 3}, 0)
    with pytest.raises(BadInput, match="needs at least"):
        manoeuvres.build("brake", 2.0, {}, 0)


def test_presmoothed_coarse_paths_are_interpolated():
    """A path that says it is already C2-smoothed (accelcal.sim.path.traffic) is not smoothed a second time."""
    t = np.arange(0, 10, 1 / 15)
    ref = ReferencePath(t, 20.0 * t, np.zeros_like(t), np.zeros_like(t), np.full_like(t, 20.0),
                        {"smoothing": {"tau_s": 0.25}})
    assert spline.fit(ref).method == "interpolate"
