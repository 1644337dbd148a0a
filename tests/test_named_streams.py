"""Named random streams (issue 35): every draw of a unit and of a drive takes its stream by name
(:func:`accelcal.sim.seeds.streams`), today's names give exactly the generators the positional
``spawn(10)`` / ``spawn(8)`` gave, and a new term takes a stream of its own and moves no other.

``STORED`` was computed from main bde6d8a, *before* the streams were named (the same
:func:`_fingerprint` run on that code): every shipped preset as it ships, and with every term
switched on at a non-zero spread (``+all``), so that every stream of the seed tree is drawn.
"""
from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

from accelcal.core import resources
from accelcal.sim import seeds
from accelcal.sim.sensor import chain, spec_file, thermal
from accelcal.sim.sensor import unit as sensor_unit

#: every term on at a non-zero magnitude, so every named stream is drawn
ALL_ON = {
    "bias.offset_3sigma_mg": [3.0, 2.0, 1.0], "bias.turn_on_mg": [1.0, 2.0, 0.5],
    "scale.error_3sigma_ppm": 3000.0, "scale.quadratic_3sigma_pct_fs": 0.3, "scale.cubic_3sigma_pct_fs": 0.2,
    "scale.cross_ip_3sigma_ug_per_g2": 100.0, "scale.cross_io_3sigma_ug_per_g2": 80.0,
    "scale.micro_rms_ug": [200.0, 100.0, 50.0],
    "misalignment.enabled": True, "misalignment.cross_axis_3sigma_pct": 1.0, "misalignment.mounting_3sigma_deg": 1.0,
    "temperature.enabled": True,
    "temperature.bias_3sigma_mg_per_k": 0.1, "temperature.scale_3sigma_ppm_per_k": 100.0,
    "temperature.bias2_3sigma_mg_per_k2": 0.01, "temperature.scale2_3sigma_ppm_per_k2": 1.0,
    "temperature.hysteresis_3sigma_mg": 2.0, "temperature.hysteresis_width_k": 0.5,
    "rectification.enabled": True, "rectification.vre_3sigma_ug_per_g2": 300.0,
    "noise.enabled": True, "noise.density_ug": 100.0, "gauss_markov.enabled": True, "gauss_markov.sigma_ug": 50.0,
    "gauss_markov.tau_s": 1.0,
    "flicker.enabled": True, "flicker.b_ug": 30.0, "random_walk.enabled": True, "random_walk.k_ug_rts": 10.0,
    "vibration.enabled": True, "vibration.random_g2_hz": 1e-4, "vibration.engine_rpm": 3000.0,
    "vibration.orders": [1.0, 2.0], "vibration.order_amp_mg": [[10.0, 5.0, 2.0], [3.0, 2.0, 1.0]],
    "gyro.enabled": True, "gyro.bias_3sigma_dps": 1.0, "gyro.turn_on_dps": 0.1, "gyro.scale_3sigma_ppm": 1000.0,
    "gyro.cross_axis_3sigma_pct": 1.0, "gyro.density_mdps": 5.0, "gyro.flicker_b_dph": 10.0,
    "gyro.rw_k_mdps_rts": 0.1, "gyro.g_sens_3sigma_dps_per_g": 0.1, "gyro.tc_bias_3sigma_dps_per_k": 0.01,
    "gyro.tc_scale_3sigma_ppm_per_k": 100.0,
    "temp_sensor.enabled": True, "temp_sensor.offset_3sigma_c": 1.0, "temp_sensor.noise_c": 0.1,
}

#: _fingerprint of every preset on main bde6d8a, before the streams were named
STORED = {
    "adxl355": {
        "a_raw": "2ec7704bd38ca540", "oracle": "bce6d40b83446eb0", "temp": "90a286eac5862778",
        "unit_0_0": "8bd1f4d9e59ac0a3", "unit_1_2": "075856568aaaed5f", "unit_7_123456": "c1585bb9a00a2bee"},
    "adxl355+all": {
        "a_raw": "f757ae04a16ac13e", "oracle": "45f2a090cedbb513", "temp": "3f6a708451f77cb1",
        "unit_0_0": "34e93e41285d1a95", "unit_1_2": "570da0aa9115aa62", "unit_7_123456": "f01eba5079947772",
        "w_raw": "2da4529be1da543d"},
    "automotive": {
        "a_raw": "10280f17524787ce", "oracle": "43fe8492410616e4", "temp": "d2502baaefeeb04b",
        "unit_0_0": "b9a4c12bdbd31dbb", "unit_1_2": "02fa687f528b1c19", "unit_7_123456": "ec8223bd7fcef296",
        "w_raw": "e8ffebce156ae5d5"},
    "automotive+all": {
        "a_raw": "5144fa49665ae148", "oracle": "d1518b0965bb8ee8", "temp": "291f1ce70f94a11c",
        "unit_0_0": "a46000862a849a44", "unit_1_2": "4209b5d5c2166979", "unit_7_123456": "95765d071410a090",
        "w_raw": "8321bb89fe556ed1"},
    "consumer": {
        "a_raw": "adde9dabd7621d0d", "oracle": "cd07d04032bbee68", "temp": "622b1b6bd6f1579b",
        "unit_0_0": "ab238651200f0b53", "unit_1_2": "89df338c55f91421", "unit_7_123456": "49e5e050848953f8",
        "w_raw": "0de00529c1585ef6"},
    "consumer+all": {
        "a_raw": "609ad6b24dec2bfa", "oracle": "7c95621de9a34d33", "temp": "981e96048838f3d8",
        "unit_0_0": "1e064d05c6e34b69", "unit_1_2": "dab8a19a0b929c9f", "unit_7_123456": "77ca195f02a43a70",
        "w_raw": "80471670ebfe0dae"},
    "ideal": {
        "a_raw": "33b493fe937874ef", "oracle": "0eb91401e9a5a253", "temp": "c64147162b2f03c6",
        "unit_0_0": "616059b994cdee97", "unit_1_2": "678f08af954d31e6", "unit_7_123456": "678f08af954d31e6",
        "w_raw": "cefc086b5e178a7c"},
    "ideal+all": {
        "a_raw": "7ef1ae33c3e9461e", "oracle": "77ed16997c14d881", "temp": "b9695ad852c7e4a2",
        "unit_0_0": "ccd076c2fa4ac115", "unit_1_2": "1bff3e1af9d623ea", "unit_7_123456": "a5e1825be1b98e04",
        "w_raw": "28e55343d2bd4bd8"},
    "iim42652": {
        "a_raw": "c99ba1baa8375c96", "oracle": "ebae3b37cf98ffcb", "temp": "acee1e2b2dddf7a2",
        "unit_0_0": "e5668a7c405b3d53", "unit_1_2": "4a6c433a657b4134", "unit_7_123456": "9b90fb3335f78f0f",
        "w_raw": "3f91d737c32654b7"},
    "iim42652+all": {
        "a_raw": "12a04ddf6e9ea86a", "oracle": "44e1a8e2ea42920a", "temp": "239777fb79c5bb04",
        "unit_0_0": "4a38e0d4d83f151a", "unit_1_2": "be4701548de63f9b", "unit_7_123456": "d42b886628fc4c62",
        "w_raw": "4fe8492a7e978105"},
    "paper": {
        "a_raw": "4d8553939dd78e1e", "oracle": "9b3649325b447fff", "temp": "16875add276dac44",
        "unit_0_0": "5f8d08997d1ed74c", "unit_1_2": "ac40cb223bc879d9", "unit_7_123456": "dd357481f6091088"},
    "paper+all": {
        "a_raw": "bf36eba61ef5e8f3", "oracle": "66025ec62544d1fa", "temp": "1f682452e5743984",
        "unit_0_0": "9adb65ef8732ff45", "unit_1_2": "62201957f02b879e", "unit_7_123456": "0059d4be8459b0ad",
        "w_raw": "9df33de769157dee"},
    "tactical": {
        "a_raw": "a723c6f4a2fba8ba", "oracle": "d610572c18a2a2bb", "temp": "b989574c4168fcc3",
        "unit_0_0": "cd6b5de9bb126c24", "unit_1_2": "ff857b864ec47dde", "unit_7_123456": "df5428463e0fd5ae",
        "w_raw": "d8917f1ed96b90ae"},
    "tactical+all": {
        "a_raw": "dbc6e68678a03587", "oracle": "109907768de9832e", "temp": "b5cb8f48d88fc445",
        "unit_0_0": "39fee9728e525504", "unit_1_2": "0177335e0e08fee5", "unit_7_123456": "dae69eed77b6c47b",
        "w_raw": "ce2bd42f8e8d9939"},
}
#: a_raw, w_raw and temp of a 20 s kinematic highway drive (seed 3) of the automotive preset, bde6d8a
STORED_DRIVE = {"a_raw_x": "80dfb140bb797c8d", "a_raw_y": "24bd9acdbc98d148", "a_raw_z": "8fdc9e2619bbfd3c",
                "temp": "39c306bcc0b6f381", "w_raw_x": "ded2cf90c9d50ecf", "w_raw_y": "5ab7f51fd0922050",
                "w_raw_z": "ac5839ff875c7161"}

PRESETS = sorted(resources.presets("sensor"))


def _h(*arrays) -> str:
    m = hashlib.sha256()
    for a in arrays:
        m.update(np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes())
    return m.hexdigest()[:16]


def _truth(n: int = 3000, fs: float = 1000.0):
    t = np.arange(n) / fs
    f = np.stack([0.8 * np.sin(2 * np.pi * 0.7 * t), 0.5 * np.cos(2 * np.pi * 1.3 * t), 9.8 + 0.1 * np.sin(3 * t)], 1)
    w = np.stack([0.1 * np.sin(t), 0.2 * np.cos(2 * t), 0.3 * np.sin(0.5 * t)], 1)
    temp = 20.0 + 10.0 * np.sin(2 * np.pi * t / 3.0)
    return f, w, temp, fs


def _fingerprint(spec) -> dict:
    """sha256 of every stream's use: three units (manufacture, power-up, gyro, temperature sensor),
    the chain on a fixed truth (a_raw, f_band), the gyro, the temperature reading and the oracle."""
    out = {}
    for us, pu in ((0, 0), (1, 2), (7, 123456)):
        u = sensor_unit.unit_for(spec, us, pu)
        d = u.to_dict()
        parts = list(d["realized"].values()) + [u.temp_offset_c]
        if u.gyro is not None:
            parts += list(d["gyro"]["realized"].values())
        out[f"unit_{us}_{pu}"] = _h(*parts)
    f, w, temp, fs = _truth()
    u = sensor_unit.unit_for(spec, 1, 2)
    so = chain.simulate(u, f, temp, fs, np.random.default_rng(11))
    out["a_raw"] = _h(so.a_raw, so.f_band)
    if u.gyro is not None:
        out["w_raw"] = _h(chain.simulate_gyro(u, w, f, temp, fs, np.random.default_rng(12)))
    out["temp"] = _h(thermal.read_temperature(spec.temp_sensor, u.temp_offset_c, so.temp, so.fs_out,
                                              np.random.default_rng(13)))
    out["oracle"] = _h(chain.oracle_correct(u, so.a_raw, so.temp))
    return out


def _all_fingerprints() -> dict:
    got = {}
    for name in PRESETS:
        got[name] = _fingerprint(spec_file.load_spec(name))
        got[name + "+all"] = _fingerprint(spec_file.load_spec(name, ALL_ON))
    return got


def _drive_fingerprint() -> dict:
    from accelcal.sim.pipeline import generate_drive

    d = generate_drive("highway", sensor="automotive", truth="kinematic", duration=20.0, seed=3)
    return {c: _h(d.columns[c]) for c in sorted(d.columns) if c.startswith(("a_raw_", "w_raw_")) or c == "temp"}


def test_todays_streams_are_unchanged():
    """Every preset's draws, as shipped and with every term on, are the bytes they were before the
    streams had names (the stored fingerprint of bde6d8a), and so is a 20 s drive."""
    assert set(STORED) == {p for name in PRESETS for p in (name, name + "+all")}, "a preset was added: store it"
    assert _all_fingerprints() == STORED
    assert _drive_fingerprint() == STORED_DRIVE


def test_legacy_names_are_the_old_positions():
    """Each legacy name of each draw is the child the positional code handed that term: spawn(width)
    of the root, a nested position spawn() of that child, ``()`` the root generator itself."""
    for draw, (width, names) in seeds.LEGACY.items():
        old_root, new_root = np.random.default_rng([5, 7]), np.random.default_rng([5, 7])
        children = old_root.spawn(width) if width else []
        st = seeds.streams(new_root, draw)
        for name, pos in names.items():
            if not pos:
                old = old_root
            elif len(pos) == 1:
                old = children[pos[0]]
            else:                                   # child j of child i: a fresh copy of child i spawns j + 1
                (j,) = pos[1:]
                old = np.random.default_rng([5, 7]).spawn(width)[pos[0]].spawn(j + 1)[j]
            assert np.array_equal(st(name).standard_normal(4), old.standard_normal(4)), (draw, name)
        # the root moved on as the positional code moved it (a second draw on it gets fresh children)
        assert new_root.bit_generator.seed_seq.n_children_spawned == width


def test_a_stream_is_handed_out_once_per_draw():
    st = seeds.streams(seeds.unit_rng(0), "unit")
    st("bias")
    with pytest.raises(ValueError, match="already handed out"):
        st("bias")
    assert seeds.name_key("aging") & seeds.NAME_BIT and seeds.name_key("aging") == seeds.name_key("aging")


def _add_new_terms(monkeypatch) -> dict:
    """Add a sensor error term the way a new term is added: one entry in ``unit.TERMS`` with a new
    stream name (put first, so a hand-out by position would move every other term) and its field on
    :class:`SensorUnit`; and a new noise term in the chain's noise stage (drawn before the others, at
    zero amplitude: no shipped preset has it). Returns what each drew."""
    drawn: dict = {"aging": [], "popcorn": []}

    def aging(spec, rng, k):
        x = rng.standard_normal(3) * 1e-3          # drawn on every part, a non-zero spread
        drawn["aging"].append(x)
        return (x,)

    aged = dataclasses.make_dataclass(
        "AgedUnit", [("aging", np.ndarray, dataclasses.field(default_factory=lambda: np.zeros(3)))],
        bases=(sensor_unit.SensorUnit,), frozen=True, eq=False)
    monkeypatch.setattr(sensor_unit, "SensorUnit", aged)
    monkeypatch.setattr(sensor_unit, "TERMS", (sensor_unit.Term({"aging": "m/s^2"}, None, "aging", aging),)
                        + sensor_unit.TERMS)
    add_noise = chain._add_noise

    def with_popcorn(y, fs_noise, fs_out, n2, gm, flicker, rw_k, streams):
        z = streams("popcorn").standard_normal(y.shape)   # drawn first; amplitude 0: nothing added
        drawn["popcorn"].append(z)
        add_noise(y, fs_noise, fs_out, n2, gm, flicker, rw_k, streams)

    monkeypatch.setattr(chain, "_add_noise", with_popcorn)
    return drawn


def test_a_new_term_moves_no_other_stream(monkeypatch):
    """With a new unit term and a new noise term added (both drawing), every shipped preset's raw
    samples, units and readings are the bytes stored before the streams had names."""
    drawn = _add_new_terms(monkeypatch)
    assert _all_fingerprints() == STORED
    assert _drive_fingerprint() == STORED_DRIVE
    assert drawn["aging"] and drawn["popcorn"]                     # the new terms did draw
    assert hasattr(sensor_unit.unit_for(spec_file.load_spec("consumer"), 3, 1), "aging")


def test_a_new_term_draws_from_its_own_stream(monkeypatch):
    """The new term's stream is the one its name keys below the draw's root, and it is none of the
    streams today's terms use."""
    drawn = _add_new_terms(monkeypatch)
    spec = spec_file.load_spec("automotive", ALL_ON)
    sensor_unit.draw_unit(spec, seeds.unit_rng(4))
    root = seeds.unit_rng(4).bit_generator.seed_seq
    own = np.random.Generator(np.random.PCG64(np.random.SeedSequence(
        root.entropy, spawn_key=(seeds.name_key("aging"),)))).standard_normal(3) * 1e-3
    np.testing.assert_array_equal(drawn["aging"][-1], own)
    st = seeds.streams(seeds.unit_rng(4), "unit")
    for name in seeds.LEGACY["unit"][1]:
        assert not np.array_equal(st(name).standard_normal(3) * 1e-3, own), name
    # the new noise term: its own stream below the drive's noise root, none of the old ones
    f, w, temp, fs = _truth()
    chain.simulate(sensor_unit.unit_for(spec, 1, 2), f, temp, fs, np.random.default_rng(11))
    noise_root = np.random.default_rng(11).bit_generator.seed_seq
    z = np.random.Generator(np.random.PCG64(np.random.SeedSequence(
        noise_root.entropy, spawn_key=(seeds.name_key("popcorn"),)))).standard_normal(12)
    np.testing.assert_array_equal(drawn["popcorn"][-1].ravel()[:12], z)
    old = seeds.streams(np.random.default_rng(11), "noise")
    for name in seeds.LEGACY["noise"][1]:
        assert not np.array_equal(old(name).standard_normal(12), z), name
