"""Ego driver styles of the highway-env scenarios (accelcal.sim.path.ego.STYLES; issue 17 'Drivers').

Measured on the kinematic truth (``a_kin`` at the sensor, sensor frame, 1 kHz) of 60 s
``highway`` drives: ``aggressive`` reaches |a_x| and |a_y| >= 3 m/s^2, ``calm`` stays under
1.5 m/s^2 on both, and ``normal`` is the ego of before the styles, bit for bit.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from accelcal.cli import main
from accelcal.core.drive import Drive
from accelcal.core.errors import BadInput
from accelcal.sim.path.ego import EGO_TAU_HEADING, EGO_TAU_LATERAL, EGO_TAU_SPEED, STYLES
from accelcal.sim.path.scenario import load_scenario, reference_path
from accelcal.sim.path.scenario_spec import with_style
from accelcal.sim.vehicle.truth import compute_truth

#: The seed 0, 20 s paths of main 101773b (before the driver styles existed), an ``idm`` and a
#: ``script`` ego: x (m) and speed (m/s) at six evenly spaced samples. A sha256 of the bytes was
#: stored here before, but the bytes are not portable across CPUs (scipy's and highway-env's
#: float kernels differ by machine: 101773b itself gives another digest on an AMD EPYC than on the
#: machine that recorded it); measured from 101773b's own code on the AMD EPYC, and the code of
#: this tree gives the same bytes as 101773b there (sha256 78c03355... for highway).
TODAY_SEED0_20S = {
    "highway": ([177.746309, 249.45549, 307.953206, 379.588125, 458.872125, 540.73239],
                [23.325909, 15.050416, 16.082152, 19.215863, 20.237517, 20.652598]),
    "highway-fast": ([150.815727, 241.361836, 307.615868, 385.040663, 492.652303, 613.64719],
                     [25.062217, 20.087745, 15.483465, 23.360629, 29.55619, 32.773096]),
}


def _peaks(style: str, seed: int, duration: float = 60.0) -> tuple[float, float, dict]:
    ref = reference_path(with_style(load_scenario("highway"), style), seed=seed, duration=duration)
    a = np.asarray(compute_truth(ref, "kinematic").a_kin)
    return float(np.abs(a[:, 0]).max()), float(np.abs(a[:, 1]).max()), ref.meta


def _check(style: str, seed: int) -> None:
    ax, ay, meta = _peaks(style, seed)
    assert meta["driver"] == style
    if style == "aggressive":
        assert ax >= 3.0 and ay >= 3.0, (ax, ay)
        assert ax <= 7.5, ax  # the dynamic car's no-lock braking limit
    else:
        assert ax < 1.5 and ay < 1.5, (ax, ay)


@pytest.mark.parametrize("style", ["aggressive", "calm"])
def test_style_excitation_60s_highway(style):
    _check(style, 0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize("style", ["aggressive", "calm"])
def test_style_excitation_60s_highway_more_seeds(style, seed):
    _check(style, seed)


def test_normal_is_todays_ego():
    n = STYLES["normal"]
    assert (n.tau_lateral, n.tau_heading, n.tau_speed) == (EGO_TAU_LATERAL, EGO_TAU_HEADING, EGO_TAU_SPEED)
    assert not (n.idm or n.brakes or n.swerves or n.match_front_speed)
    for name, (xs, speeds) in TODAY_SEED0_20S.items():
        spec = load_scenario(name)
        assert spec.ego.style == "normal" and with_style(spec, "normal") is spec
        ref = reference_path(spec, seed=0, duration=20.0)
        idx = np.linspace(0, len(ref.t) - 1, 6).astype(int)
        # 1e-5: the stored values are rounded to 1e-6; a changed ego moves them by metres
        assert ref.x[idx] == pytest.approx(xs, abs=1e-5), name
        assert ref.speed[idx] == pytest.approx(speeds, abs=1e-5), name


def test_style_key_in_the_scenario_file(tmp_path):
    body = Path(load_scenario("highway").path).read_text(encoding="utf-8")
    good = tmp_path / "hw.toml"
    good.write_text(body.replace('policy = "idm"', 'policy = "idm"\nstyle = "aggressive"'), encoding="utf-8")
    spec = load_scenario(str(good))
    assert spec.ego.style == "aggressive"
    # another style of the same file is another cached path
    assert with_style(spec, "calm").fingerprint not in ("", spec.fingerprint)
    bad = tmp_path / "typo.toml"
    bad.write_text(body.replace('policy = "idm"', 'policy = "idm"\nstyle = "agressive"'), encoding="utf-8")
    with pytest.raises(BadInput) as err:
        load_scenario(str(bad))
    msg = str(err.value)
    assert "did you mean 'aggressive'" in msg and "ego.style" in msg and "typo.toml" in msg


def test_drive_driver_flag(tmp_path, capsys):
    out = tmp_path / "d.parquet"
    assert main(["drive", "--scenario", "highway", "--driver", "agressive", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--driver" in err and "did you mean 'aggressive'" in err and not out.exists()
    assert main(["drive", "--scenario", "skidpad", "--driver", "calm", "--out", str(out)]) == 2
    assert "highway-env" in capsys.readouterr().err and not out.exists()
    assert main(["drive", "--scenario", "highway", "--driver", "aggressive", "--duration", "3",
                 "--out", str(out)]) == 0
    assert Drive.load(out).meta["reference"]["driver"] == "aggressive"
