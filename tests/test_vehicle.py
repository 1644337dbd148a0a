"""The MJCF car: parameters, contact filtering, suspension, loading errors."""
from __future__ import annotations

import math

import numpy as np
import pytest

from accelcal.core.errors import BadInput
from accelcal.sim.vehicle import control
from accelcal.sim.vehicle import car as vehicle


@pytest.fixture(scope="module")
def car():
    return vehicle.load()


def test_parameters_read_back_from_the_model(car):
    p = car.params
    assert p.mass == pytest.approx(1500.0, abs=1e-9)
    assert p.wheelbase == pytest.approx(2.7, abs=1e-9)
    assert p.track == pytest.approx(1.6, abs=1e-9)
    assert p.wheel_radius == pytest.approx(0.31, abs=2e-5)      # rolling radius, measured free rolling
    assert p.tyre_k == pytest.approx(200e3, rel=1e-3) and p.tyre_c == pytest.approx(150.0, rel=1e-3)
    assert p.cg_height == pytest.approx(0.55, abs=2e-5)
    assert 1.0 <= p.bounce_hz <= 1.5
    assert p.cg_to_front + p.cg_to_rear == pytest.approx(p.wheelbase)
    assert p.rl_wheel_y == pytest.approx(0.8)


def test_lever_arm_moves_the_imu_site():
    v = vehicle.load(vehicle.VehicleConfig(lever_arm=(1.0, -0.5, 0.25)))
    assert np.allclose(v.model.site_pos[v.model.site("imu").id], [1.0, -0.5, 0.25])
    assert v.meta()["lever_arm"] == [1.0, -0.5, 0.25]


def test_only_tyres_touch_the_road_never_the_chassis(car):
    """No geom collides by contype/conaffinity; the only contacts are the four explicit pairs, each
    tyre on its own road patch (the mocap plane the truth stage moves under that wheel)."""
    import mujoco

    m = car.model
    assert not any(m.geom_contype[g] & m.geom_conaffinity[h] for g in range(m.ngeom) for h in range(m.ngeom))
    d = mujoco.MjData(m)
    d.qpos[:] = control.settled_state(m, car)
    mujoco.mj_forward(m, d)
    pairs = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in d.contact[:d.ncon]}
    assert pairs == {tuple(sorted((m.geom(f"{w}_tyre").id, m.geom(f"patch_{w}").id))) for w in vehicle.WHEELS}


def test_whole_car_centre_of_mass_is_below_the_sprung_body_s(car):
    """Issue 17: the unsprung corners (4 x 40 kg at wheel height) pull the car's centre of mass
    down: h = (m_s h_s + 4 m_corner h_wheel) / m, checked in closed form from the model's masses."""
    p = car.params
    m_corner = (p.mass - p.sprung_mass) / 4
    h = (p.sprung_mass * p.cg_height + 4 * m_corner * p.wheel_radius) / p.mass
    assert abs(p.com_height - h) < 2e-3 and p.com_height < p.cg_height - 0.02


def test_settled_suspension_sits_at_its_design_height(car):
    m = car.model
    q = control.settled_state(m, car)
    for w in vehicle.WHEELS:
        # springref makes joint position 0 the static equilibrium; tyre sag is a few mm at most
        assert abs(q[m.joint(f"{w}_susp").qposadr[0]]) < 0.01
    assert abs(q[2] - car.params.cg_height) < 0.01


def test_body_bounce_frequency_matches_closed_form(car):
    """Free heave response after a 3 cm push: frequency within 15 % of sqrt(4k/m_s)/(2 pi)
    (the tyre contact is in series and the damping ratio 0.3 lowers the damped frequency)."""
    import mujoco

    m = car.model
    d = mujoco.MjData(m)
    d.qpos[:] = control.settled_state(m, car)
    d.qpos[2] -= 0.03
    for w in vehicle.WHEELS:
        d.qpos[m.joint(f"{w}_susp").qposadr[0]] += 0.03
    z = []
    for _ in range(3000):
        mujoco.mj_step(m, d)
        z.append(d.qpos[2])
    z = np.asarray(z) - np.mean(z[-500:])
    up = np.nonzero((z[:-1] < 0) & (z[1:] >= 0))[0]
    assert len(up) >= 2
    f_damped = 1.0 / (np.diff(up).mean() * m.opt.timestep)
    zeta = car.params.damper_c / (2 * math.sqrt(car.params.spring_k * car.params.sprung_mass / 4))
    f_expected = car.params.bounce_hz * math.sqrt(1 - zeta ** 2)
    assert f_damped == pytest.approx(f_expected, rel=0.15)


def test_unknown_model_is_bad_input():
    with pytest.raises(BadInput, match="does not exist"):
        vehicle.load(vehicle.VehicleConfig(model="no-such-car"))


def test_broken_mjcf_is_bad_input(tmp_path):
    p = tmp_path / "broken.xml"
    p.write_text("<mujoco><worldbody><body name='x'><geom type='sphere'/></worldbody>")
    with pytest.raises(BadInput, match="broken MJCF"):
        vehicle.load(vehicle.VehicleConfig(model=str(p)))


def test_mjcf_without_the_contract_is_bad_input(tmp_path):
    p = tmp_path / "ball.xml"
    p.write_text("<mujoco><worldbody><body name='chassis'><freejoint name='root'/>"
                 "<geom type='sphere' size='0.1'/></body></worldbody></mujoco>")
    with pytest.raises(BadInput, match="lacks the site 'imu'"):
        vehicle.load(vehicle.VehicleConfig(model=str(p)))


@pytest.mark.parametrize("lever", [(0, 0), (0, float("nan"), 0), (5.0, 0, 0), "abc"])
def test_bad_lever_arm_is_bad_input(lever):
    with pytest.raises(BadInput, match="lever"):
        vehicle.load(vehicle.VehicleConfig(lever_arm=lever))


def test_cli_unknown_vehicle_exits_2(tmp_path, capsys):
    from accelcal.cli import main

    rc = main(["drive", "--scenario", "static", "--duration", "2", "--vehicle", "nosuch",
               "--out", str(tmp_path / "d.parquet")])
    assert rc == 2
    assert "nosuch" in capsys.readouterr().err
    assert not (tmp_path / "d.parquet").exists()
