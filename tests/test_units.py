"""One table of units and one gravity constant (issue 35, :mod:`accelcal.core.units`): every unit a
spec key carries converts through the table, the spec, the unit draw and ``sensors --si`` use it,
and ``sensors --show P --si`` prints SI units for every shipped preset."""
from __future__ import annotations

import json
import math
from dataclasses import fields

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.core import resources, units
from accelcal.core.units import G0, QUANTITIES, UNITS
from accelcal.sim.sensor import spec as sensor_spec
from accelcal.sim.sensor import spec_file

#: every SI unit the table converts to (each is its own SI unit, factor 1)
SI = {u.si for u in UNITS.values()}


def _schema_keys():
    """(section, key, unit, dim) of every key of the schema (the dataclasses are the schema)."""
    return [(sec, f.name, f.metadata["unit"], f.metadata["dim"])
            for sec, cls in sensor_spec.SECTIONS.items() for f in fields(cls)]


def test_standard_gravity_is_the_cgpm_value():
    """3rd CGPM (1901): "la valeur adoptée ... est 980,665 cm/s^2"; the spec's G0 is this one object."""
    assert G0 == 980.665e-2
    assert sensor_spec.G0 is G0


def test_every_spec_key_unit_is_in_the_one_table():
    keys = _schema_keys()
    assert len(keys) == sum(len(fields(c)) for c in sensor_spec.SECTIONS.values()) > 90   # the whole schema
    for sec, key, unit, dim in keys:
        assert unit in UNITS, f"{sec}.{key}: unit {unit!r} is not in accelcal.core.units.UNITS"
        assert unit in QUANTITIES[dim], f"{sec}.{key}: {unit!r} is not a spelling of {dim!r}"
        u = UNITS[unit]
        assert u.si in SI and math.isfinite(u.factor) and u.factor > 0
        x = np.array([1.5, -2.0, 0.25])
        np.testing.assert_array_equal(units.to_si(x, unit), x * u.factor)
        if u.parts:                                            # the stepwise form is the same factor
            assert math.prod(u.parts) == pytest.approx(u.factor, rel=1e-15)
            np.testing.assert_allclose(units.to_si(x, unit, stepwise=True), x * u.factor, rtol=1e-15)


def test_the_table_is_consistent():
    """Each SI unit is its own, factor 1; each quantity has one SI unit (a temperature difference:
    K or degC, both 1); every spelling of a quantity is in the table; the spec's view is the table."""
    for si in SI:
        assert UNITS[si].si == si and UNITS[si].factor == 1.0, si
    for dim, spellings in QUANTITIES.items():
        assert set(spellings) <= set(UNITS), dim
        sis = {UNITS[s].si for s in spellings}
        if dim == "temp_diff":
            assert sis == {"K", "degC"} and {UNITS[s].factor for s in spellings} == {1.0}
        else:
            assert len(sis) == 1, (dim, sis)
    assert sensor_spec.UNITS == {d: {s: UNITS[s].factor for s in sp} for d, sp in QUANTITIES.items()}


@pytest.mark.parametrize("unit, si, closed_form", [
    ("mg", "m/s^2", 1e-3 * G0),
    ("ug", "m/s^2", 1e-6 * G0),
    ("g", "m/s^2", G0),
    ("ug/sqrt(Hz)", "m/s^2/rtHz", 1e-6 * G0),
    ("ug/rtHz", "m/s^2/rtHz", 1e-6 * G0),
    ("m/s/rth", "m/s^2/rtHz", 1.0 / math.sqrt(3600.0)),      # 1 sqrt(h) = 60 sqrt(s)
    ("ug/rts", "m/s^2/rts", 1e-6 * G0),
    ("ppm", "1", 1e-6),
    ("%", "1", 0.01),
    ("ppm/K", "1/K", 1e-6),
    ("mg/K", "m/s^2/K", 1e-3 * G0),
    ("ug/g^2", "1/(m/s^2)", 1e-6 / G0),
    ("g^2/Hz", "(m/s^2)^2/Hz", G0 ** 2),
    ("deg", "rad", math.radians(1.0)),
    ("rpm", "Hz", 1.0 / 60.0),                               # 1 rev/min = 1/60 rev/s
    ("dps", "rad/s", math.radians(1.0)),
    ("deg/h", "rad/s", math.radians(1.0) / 3600.0),
    ("mdps/rtHz", "rad/s/rtHz", math.radians(1e-3)),
    ("deg/h/rth", "rad/s/rts", math.radians(1.0) / 3600.0 / math.sqrt(3600.0)),
    ("dps/g", "rad/s/(m/s^2)", math.radians(1.0) / G0),
    ("degC", "degC", 1.0),
])
def test_factor_against_a_closed_form(unit, si, closed_form):
    assert UNITS[unit].si == si
    assert UNITS[unit].factor == pytest.approx(closed_form, rel=1e-14)


def test_rpm_is_one_sixtieth_of_a_hertz_as_the_chain_reads_it():
    """``vibration.engine_rpm`` enters the chain as ``order * rpm / 60`` Hz: 1/60 is its factor to
    SI, and a value written in its own unit is that number exactly."""
    spec = spec_file.load_spec("consumer", {"vibration.engine_rpm": "3000 rpm"})
    assert spec.vibration.engine_rpm == 3000.0
    assert units.to_si(spec.vibration.engine_rpm, "rpm") == pytest.approx(50.0, rel=1e-15)


def test_explicit_units_convert_through_the_table():
    """Every float / vec3 / pair key of a preset, written as its SI value with the SI unit, loads
    back to the preset's value (the ratio of the table's two factors)."""
    base = spec_file.load_spec("automotive")
    overrides, want = {}, {}
    for sec, key, unit, dim in _schema_keys():
        kind = next(f.metadata["kind"] for f in fields(sensor_spec.SECTIONS[sec]) if f.name == key)
        si = UNITS[unit].si
        if kind not in ("float", "vec3", "pair") or si == unit or si not in QUANTITIES[dim]:
            continue
        v = getattr(getattr(base, sec), key)
        to = (lambda x: f"{x * UNITS[unit].factor!r} {si}")
        overrides[f"{sec}.{key}"] = to(v) if kind == "float" else [to(x) for x in v]
        want[(sec, key)] = v
    assert len(want) > 40
    spec = spec_file.load_spec("automotive", overrides)
    for (sec, key), v in want.items():
        np.testing.assert_allclose(getattr(getattr(spec, sec), key), v, rtol=1e-12, atol=0, err_msg=f"{sec}.{key}")


def test_a_unit_of_another_quantity_is_refused():
    with pytest.raises(Exception, match="unknown unit 'deg'"):
        spec_file.load_spec("consumer", {"noise.density_ug": "3 deg"})


@pytest.mark.parametrize("preset", sorted(resources.presets("sensor")))
def test_sensors_show_si_prints_si_units(preset, capsys):
    """``accelcal sensors --show P --si``: every row of every section is in an SI unit and its value
    is the preset's own value times the table's factor."""
    assert main(["sensors", "--show", preset, "--si", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    spec, si = out["spec"], out["si"]
    schema = sensor_spec.SensorSpec.schema()
    rows = 0
    for sec, table in spec.items():
        if not isinstance(table, dict):
            continue
        assert len(si[sec]) == len(table), sec
        for (key, v), (si_key, row) in zip(table.items(), si[sec].items()):
            unit = schema[sec][key]["unit"]
            assert row["unit"] in SI or row["unit"] == "1 (of full scale)", (preset, sec, key, row["unit"])
            assert row["unit"] == UNITS[unit].si or key.endswith("_pct_fs")
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                assert row["value"] == pytest.approx(v * UNITS[unit].factor, rel=1e-11), (sec, key)
            rows += 1
    assert rows == sum(len(keys) for keys in schema.values())              # every key of the schema shown
    assert main(["sensors", "--show", preset, "--si"]) == 0
    text = capsys.readouterr().out
    assert f"SI units (1 g = {G0:g} m/s^2)" in text.splitlines()[0]
    for line in text.splitlines()[1:]:
        if " = " in line:
            unit = line.split("  # ", 1)[1].split("  (preset:")[0]
            assert unit in SI or unit == "1 (of full scale)", line
