"""``sigma_convention`` (issue 24): how a datasheet's "typ +-" figures, the ``*_3sigma`` spreads, are
read. The same unit seed draws the same standard normals, so a unit read as 1 sigma deviates from the
part's mean by exactly 3x the deviation of the unit read as 3 sigma (a closed form), and a bad value is
refused naming the file and the key."""
from __future__ import annotations

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.core.errors import BadInput
from accelcal.sim.sensor.spec_file import load_spec
from accelcal.sim.sensor.unit import unit_for

FIELDS = ("bias", "scale", "k2", "k3", "tc_bias", "tc_scale")


def test_one_sigma_spreads_are_three_times_the_three_sigma_ones():
    three = load_spec("consumer")
    one = load_spec("consumer", {"sigma_convention": "1sigma"})
    assert three.sigma_convention == "3sigma" and one.sigma_convention == "1sigma"
    for seed in (0, 1, 7):
        a, b = unit_for(three, seed, 0), unit_for(one, seed, 0)
        for f in FIELDS:
            va, vb = np.asarray(getattr(a, f)), np.asarray(getattr(b, f))
            if not va.any():
                continue
            # every mean of the consumer preset is 0: the deviation is the value
            np.testing.assert_allclose(vb, 3.0 * va, rtol=1e-12, err_msg=f)
        off = ~np.eye(3, dtype=bool)
        np.testing.assert_allclose(np.asarray(b.cross)[off], 3.0 * np.asarray(a.cross)[off], rtol=1e-12)
        # the turn-on repeatability is a 1 sigma figure already: the convention leaves it alone
        np.testing.assert_array_equal(a.turn_on, b.turn_on)


def test_every_preset_states_its_convention():
    from accelcal.sim.sensor.spec_file import list_presets

    for p in list_presets():
        assert "sigma_convention" in open(p["path"]).read(), p["name"]


def test_unknown_convention_is_refused_naming_file_and_key(tmp_path, capsys):
    bad = tmp_path / "part.toml"
    bad.write_text('name = "part"\nsigma_convention = "2sigma"\n')
    with pytest.raises(BadInput) as exc:
        load_spec(str(bad))
    assert exc.value.field == "key 'sigma_convention'" and str(bad) in str(exc.value.source)
    assert main(["sensors", "--show", str(bad)]) == 2
    err = capsys.readouterr()[1].strip().splitlines()
    assert len(err) == 1 and "sigma_convention" in err[0] and "part.toml" in err[0]
