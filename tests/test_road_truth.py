"""Issue 17: the truth on real roads with real tyres -- quarter car on ISO 8608 roughness, grade in
both truth modes, tyre slip under the encoder, roll and pitch in the passenger-car band, understeer."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from accelcal.sim import pipeline

from accelcal.sim.path import manoeuvres

from accelcal.sim.path import road

from accelcal.sim.path import scenario

from accelcal.sim.vehicle import truth

from accelcal.sim.vehicle import tyre

from accelcal.sim.vehicle import car as vehicle
from accelcal.sim.path.road import RoadSpec

G = 9.81


def _straight(speed: float, duration: float, spec: RoadSpec, name: str = "straight") -> object:
    """A straight constant-speed path carrying ``spec`` as its road (what a scenario's [road] gives)."""
    ref = manoeuvres.build("slalom", duration, {"speed": speed, "amplitude": 0.0, "lead_in": 0.0}, 0)
    meta = {**ref.meta, "scenario": name, "seed": 0, "surface": spec.to_dict()}
    return type(ref)(ref.t, ref.x, ref.y, ref.heading, ref.speed, meta)


def _corner_car(x: float, y: float) -> vehicle.Vehicle:
    """The car with its imu on the body right above a wheel (z of the centre of mass)."""
    return vehicle.load(vehicle.VehicleConfig(lever_arm=(x, y, 0.0)))


# -- roughness: the quarter car ------------------------------------------------------------------

@pytest.fixture(scope="module")
def rough_runs():
    """Dynamic truth, 30 s straight at 20 m/s on classes A-D, sensor above the front-left wheel."""
    p = vehicle.load().params
    car = _corner_car(p.cg_to_front, p.track / 2)
    out = {}
    for cls in "ABCD":
        ref = _straight(20.0, 30.0, RoadSpec(roughness=cls))
        tr = truth.compute_truth(ref, "dynamic", vehicle=car)
        keep = tr.t > 2.0
        out[cls] = (tr, float(np.std(tr.f[keep, 2])))
    return out


def test_body_corner_vertical_acceleration_matches_the_analytic_quarter_car(rough_runs):
    """Class C at 20 m/s: the body above the wheel moves like the quarter car of the model's own
    masses, spring, damper and tyre (sim.road.quarter_car_accel_rms) within 25 % (measured 0.97;
    the centre of mass sees 0.49 of it: it averages four independent corner inputs)."""
    p = vehicle.load().params
    analytic = road.quarter_car_accel_rms(p.sprung_mass / 4, p.unsprung_mass, p.spring_k, p.damper_c,
                                          p.tyre_k, p.tyre_c, road.ISO8608["C"], 20.0)
    measured = rough_runs["C"][1]
    assert 0.75 < measured / analytic < 1.25, (measured, analytic)
    # the road is what the MuJoCo car rolls on: its surface statistics are the class's
    stats = rough_runs["C"][0].surface
    want = math.sqrt(road.band_variance(road.ISO8608["C"]))
    assert stats["class"] == "C" and 0.7 < stats["rms_left"] / want < 1.3


def test_road_classes_order_as_their_psd(rough_runs):
    """A < B < C < D, each class doubling the profile's RMS (Gd x 4): the response about doubles too."""
    rms = [rough_runs[c][1] for c in "ABCD"]
    assert all(b > 1.5 * a for a, b in zip(rms, rms[1:])), rms


def test_smooth_road_is_the_old_flat_road():
    """A [road] that is flat changes nothing: no surface in the path, bit-identical truth."""
    ref = manoeuvres.build("brake", None, {}, 0)
    flat = _straight(15.0, 5.0, RoadSpec())
    assert truth._road_spec(flat) is None and truth._road_spec(ref) is None
    a = truth.compute_truth(_straight(15.0, 5.0, RoadSpec()), "dynamic")
    b = truth.compute_truth(manoeuvres.build("slalom", 5.0, {"speed": 15.0, "amplitude": 0.0, "lead_in": 0.0}, 0),
                            "dynamic")
    assert np.array_equal(a.f, b.f) and not a.surface


# -- grade -------------------------------------------------------------------------------------

@pytest.mark.parametrize("mode", ["kinematic", "dynamic"])
def test_constant_grade_puts_gravity_into_f_x_not_a_kin_x(mode):
    """5 % climb at 15 m/s: a_kin_x = 0 +- 0.01 in both modes. f_x = g sin(atan 0.05) +- 2 % holds in
    the kinematic mode (to 1e-9); the dynamic car's body also pitches back on its springs (the
    weight's along-road component transfers load to the rear axle as a 0.05 g acceleration would:
    0.05 x 2.6 deg/g = 0.13 deg), and its sensor reads g sin(-pitch) of its own attitude (0.512, +4.6 %)."""
    tr = truth.compute_truth(_straight(15.0, 20.0, RoadSpec(grade=((0.0, 0.05),))), mode)
    keep = tr.t > 4.0
    fx = tr.f[keep, 0].mean()
    expected = G * math.sin(math.atan(0.05))
    assert abs(tr.a_kin[keep, 0].mean()) < 0.01 and np.sqrt(np.mean(tr.a_kin[keep, 0] ** 2)) < 0.01
    assert np.allclose(tr.extra["grade"], 0.05)
    if mode == "kinematic":
        assert abs(fx / expected - 1) < 1e-6
        assert abs(tr.f[keep, 2].mean() - G * math.cos(math.atan(0.05))) < 1e-6
    else:
        pitch = tr.extra["pitch"][keep].mean()
        assert abs(fx - G * math.sin(-pitch)) < 0.005 * expected   # what the body's attitude says
        extra = -pitch - math.atan(0.05)                            # the suspension's share
        assert 0.0005 < extra < 0.004 and abs(fx / expected - 1) < 0.08


def test_hills_and_banking_move_f_x_f_y_f_z_in_kinematic_mode():
    """A crest (grade falling) lifts the car off its springs: f_z < g cos(grade) there, by
    v^2 grade' (the road's vertical curvature); a bank tilts gravity into f_y = g sin(bank)."""
    spec = RoadSpec(grade=((0.0, 0.04), (100.0, -0.04)), bank=((0.0, 0.0), (50.0, 5.0)))
    tr = truth.compute_truth(_straight(10.0, 15.0, spec), "kinematic")
    s = tr.v.cumsum() / tr.physics_hz
    crest = (s > 45) & (s < 55)
    curv = -0.08 / 100 * 1.875          # the smootherstep's steepest slope: 15/8 of the mean
    assert tr.f[crest, 2].min() < G - 0.9 * 10.0 ** 2 * abs(curv) * 0.9
    banked = s > 110
    cos_g = 1 / math.sqrt(1 + 0.04 ** 2)
    assert abs(tr.f[banked, 1].mean() - G * cos_g * math.sin(math.radians(5.0))) < 2e-3


# -- tyres ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def brake_drive():
    """Steady 0.6 g stop from 25 m/s (dynamic), the automotive sensor, the encoder's rolling radius exact
    (radius_spread 0: its error would add to the slip's)."""
    ref = manoeuvres.build("brake", None, {"decel": 0.6 * G}, 0)
    return pipeline.generate_drive(ref, truth="dynamic", seed=0, radius_spread=0.0)


def test_braked_encoder_wheel_slips_a_few_per_cent(brake_drive):
    """Issue 17: 1-4 % longitudinal slip at 0.6 g (measured 1.2 %; 1.9 % before issue 27 counted the unloaded
    tyre's larger rolling radius as slip), and the encoder's acceleration is off by slip x deceleration
    there, plus the rear tyres' unloading: r_eff grows by kappa dF / (k_t r0), 0.1 x 0.87 kN / 200 kN/m /
    0.31 m = 0.14 %, in all (|s| + 0.0014) 5.9 m/s^2 (measured 0.080 against 0.076; 0.03 RMS at cruise)."""
    d = brake_drive
    t, slip = d["t"], d["slip"]
    cruise = (t > 0.5) & (t < 2.5)
    braking = (t > 4.0) & (t < 6.0)
    assert np.all(np.abs(d["a_kin_x"][braking] + 0.6 * G) < 0.3)
    assert 0.01 < -slip[braking].mean() < 0.04
    assert abs(slip[cruise].mean()) < 0.003
    err = d["a_enc"] - d["a_kin_x"]
    expected = (-slip[braking].mean() + 0.0014) * 0.6 * G
    assert 0.85 * expected < err[braking].mean() < 1.2 * expected, (err[braking].mean(), expected)
    rms = {k: float(np.sqrt(np.mean(err[m] ** 2))) for k, m in (("cruise", cruise), ("braking", braking))}
    assert rms["braking"] > 3 * rms["cruise"], rms


def test_slip_stiffness_is_the_magic_formula_curve():
    """C(F_z) = p_Ky1 F_z0 sin(2 atan(F_z / (p_Ky2 F_z0))): closed form at F_z = p_Ky2 F_z0 (sin(pi/2)),
    concave, 0 off the ground; the slip ratio floors its speed at rest."""
    assert tyre.slip_stiffness(tyre.P_KY2 * tyre.F_Z0) == pytest.approx(tyre.P_KY1 * tyre.F_Z0)
    c = tyre.slip_stiffness([2000.0, 3000.0, 4000.0])
    assert c[1] - c[0] > c[2] - c[1] > 0 and tyre.slip_stiffness(-5.0) == 0.0
    assert tyre.slip_ratio(10.5, 10.0) == pytest.approx(0.05)
    assert tyre.slip_ratio(0.1, 0.0) == pytest.approx(0.1 / tyre.SLIP_SPEED_FLOOR)


def _pose_angles(d):
    """(roll, pitch) of the drive's pose columns (the imu site is aligned with the chassis)."""
    w, x, y, z = (d[k] for k in ("qw", "qx", "qy", "qz"))
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    return roll, pitch


def test_roll_and_pitch_gradients_from_the_drive_pose(brake_drive):
    """Roll 3-7 deg/g on the skidpad, pitch 1-3 deg/g under braking (issue 17's passenger-car band),
    both from the drive file's quaternion columns (measured 5.5 and 2.7)."""
    sk = pipeline.generate_drive("skidpad", truth="dynamic", duration=20.0, seed=0)
    keep = sk["t"] > 8
    roll, _ = _pose_angles(sk)
    roll_per_g = abs(np.degrees(roll[keep].mean())) / (abs(sk["a_kin_y"][keep].mean()) / G)
    assert 3.0 <= roll_per_g <= 7.0, roll_per_g
    d = brake_drive
    braking = (d["t"] > 4.0) & (d["t"] < 6.0)
    _, pitch = _pose_angles(d)
    pitch_per_g = abs(np.degrees(pitch[braking].mean())) / (abs(d["a_kin_x"][braking].mean()) / G)
    assert 1.0 <= pitch_per_g <= 3.0, pitch_per_g


def test_understeer_gradient_and_slip_angles_on_the_skidpad():
    """ISO 4138 constant radius (40 m) at 6, 12 and 14 m/s: steer = L / R + K a_y / g with
    K in 1-5 deg/g (the range usually quoted for passenger cars; measured 2.0), and axle slip angles of
    0.5-3 deg at 0.37 g (cornering coefficients of 10-20 per rad: 1-2 deg; measured 1.7 front, 1.0
    rear), front above rear (an understeering car)."""
    car = vehicle.load(vehicle.VehicleConfig(lever_arm=(0.0, 0.0, 0.0)))
    p = car.params
    rows = []
    for v in (6.0, 12.0, 14.0):
        tr = truth.compute_truth(manoeuvres.build("skidpad", 20.0, {"radius": 40.0, "speed": v}, 0), "dynamic",
                                 vehicle=car)
        keep = tr.t > 10
        rows.append((tr.a_kin[keep, 1].mean() / G, np.degrees(tr.steer[keep].mean()), tr, keep))
    K, delta0 = np.polyfit([r[0] for r in rows], [r[1] for r in rows], 1)
    assert 1.0 <= K <= 5.0, K
    assert abs(delta0 - np.degrees(p.wheelbase / 40.0)) < 0.3
    _, delta, tr, keep = rows[1]
    vel = np.gradient(tr.pos, 1 / tr.physics_hz, axis=0)
    w, x, y, z = tr.quat.T
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    vx = np.cos(yaw) * vel[:, 0] + np.sin(yaw) * vel[:, 1]
    vy = -np.sin(yaw) * vel[:, 0] + np.cos(yaw) * vel[:, 1]
    r = tr.w[:, 2]
    a_rear = -np.degrees(np.arctan((vy - r * p.cg_to_rear) / vx)[keep].mean())
    a_front = delta - np.degrees(np.arctan((vy + r * p.cg_to_front) / vx)[keep].mean())
    assert 0.5 < a_rear < a_front < 3.0, (a_front, a_rear)


# -- drives on a scenario's road ----------------------------------------------------------------

def test_scenario_road_reaches_the_drive(tmp_path):
    """country-road: the grade column follows its hills (+-6 %), meta carries the road's spec and
    statistics; the kinematic car rides the smooth surface (roughness is the dynamic mode's)."""
    d = pipeline.generate_drive("country-road", truth="kinematic", duration=30.0, seed=0, sensor="ideal")
    assert d["grade"].max() == pytest.approx(0.06, abs=1e-9)
    assert d.meta["surface"]["spec"]["roughness"] == "C" and d.meta["surface"]["stats"]["class"] == "C"
    assert "slip" not in d.columns      # no tyres in the kinematic mode
    spec = scenario.load_scenario("country-road")
    assert not replace(spec.road, roughness=None).is_flat


def test_viewer_road_follows_the_hills():
    """The Rerun scene's asphalt is laid at the road's height under the car on a hilly road (not at
    z = 0, where the car would float metres above it), and stays at z = 0 on a level one."""
    from accelcal.viewer.drive_log import ground_height, road_surface

    d = pipeline.generate_drive("country-road", truth="kinematic", duration=30.0, seed=0, sensor="ideal")
    ground = ground_height(d)
    verts, _ = road_surface(d, [], ground)
    rise = d["z"] - d["z"][0]
    assert rise.max() > 3.0                                   # the hill: metres, not centimetres
    for i in (0, d.n // 2, d.n - 1):
        near = np.argmin(np.hypot(verts[:, 0] - d["x"][i], verts[:, 1] - d["y"][i]))
        assert abs(verts[near, 2] - (rise[i] - 0.03)) < 0.15, (i, verts[near], rise[i])
    flat = pipeline.generate_drive("slalom", truth="kinematic", duration=5.0, seed=0, sensor="ideal")
    assert ground_height(flat) is None and road_surface(flat, [])[0][:, 2].max() < 0
