"""The demo's settings (``accelcal demo`` / ``make demo``), apart from the demo itself: the CLI
reads its defaults to build ``--help`` without importing torch and the simulator.

The default protocol, measured (consumer unit 0, dynamic truth, band-limited truth f_band): the
training mix covers x from -7.0 to 3.9 m/s^2 (highway, accel-brake) and y from -7.9 to 8.0
(slalom); the test scenario ``intersection`` is in none of it, excites every axis and STOPS: the
car brakes to the stop line, waits and turns left across traffic. With drive seeds 0, 2, 4, 6, 8
(the five repeats) the RMS of its truth about the mean is 1.14-1.19 (x), 1.15-1.28 (y) and
0.051-0.058 (z) m/s^2, against a noise of ~0.0056 (floor_static), and the standstill estimator
(the demo's online protocol, ``accelcal.calib.online``) finds 103, 110, 119, 110 and 61 standstill
rows (0.6-1.2 s of rest) in the five test drives. Of the 22 scenarios only static, stop-and-go,
cold-start, brake, accel-brake and intersection stand still; accel-brake is a training drive,
brake and stop-and-go leave y unexcited (straight lines), static and cold-start move nothing or
last 20 minutes. The earlier test scenario, u-turn, never stops (0 standstill rows in 5 of 5
repeats): its online table equalled the offline one to 8.7e-18 m/s^2 (issue 37).
Seeds are 2 apart because highway-env draws the same traffic for some neighbouring seeds (u-turn
0 and 1, 4 and 5 give the same path); 0, 2, 4, 6, 8 are five different paths of highway.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from accelcal.core.errors import BadInput

from accelcal.calib.online import check_method


#: the demo's pool when it has drives to simulate: this machine's cores, at most 2 (the default protocol has
#: 4 drives per repeat and 5 repeats; more workers than cores only share them)
AUTO_WORKERS = min(2, os.cpu_count() or 1)


@dataclass(frozen=True)
class DemoConfig:
    out: Path = Path("out/demo")
    train: tuple[str, ...] = ("highway", "slalom", "accel-brake")   # scenarios of the training mix
    #: the test drive of the protocols that use stops (offline, and online ``standstill``): a scenario
    #: none of ``train`` is, which stands still in every repeat (module docstring). A test drive that
    #: never stops, for a GNSS-aided online estimator, gets its own field beside this one (a later
    #: issue; ``accelcal.evaluate.demo`` scores every protocol on its own test drive's section)
    test: str = "intersection"
    sensor: str = "consumer"
    truth: str = "dynamic"
    duration: float | None = None      # length of every drive in s; None: each scenario's own
    seed: int = 0                      # the unit; repeat r's drives and initial weights use seed + 2 r
    repeats: int = 5
    reference: str = "truth"
    timing: str = "band"
    axes: str = "xyz"
    trainers: str = "all"
    features: str = "taps"
    hidden: tuple[int, ...] = (3,)
    #: the online protocol beside the offline one (accelcal.calib.online): the same models, each test
    #: output corrected by a causal estimate of the new power-up's offset; "none" shows offline only
    online: str = "standstill"
    #: the epoch cap of the first-order trainers (gd, adam) in the demo; None: their own (1000, 3000).
    #: Measured on the default protocol (5 repeats, 2026-12-25): uncapped they ran 6-362 (gd) and 131-164
    #: (adam: its max_fail 100 runs 100 epochs past its best) epochs, best validation epochs 0-21 and 356
    #: (gd; the 356 one 2e-6 m/s^2 better than its epoch 60) and 31-64 (adam); 2.7 s of the warm demo's
    #: ~11 s of CPU at load 3.3 on 2 cores (10.5 s of ~20 wall at load 7). At 60, 1.1 s: gd keeps its
    #: uncapped weights in 4 of 5 repeats (its RMSEs move by <= 0.01 %), adam in 1 (<= 5.6 % on one
    #: repeat and axis, <= 1.2 % in the means), the verdicts are those of the uncapped run (LM against
    #: gd and adam: no difference, both protocols), and each capped fit takes at most 4-5x the CPU of
    #: LM's whole fit (one Levenberg-Marquardt epoch, min_grad). The demo says in
    #: how many repeats the cap stopped each and whether it was still improving there. An epoch cap, not
    #: a time cap: the numbers must not depend on the machine's load
    first_order_epochs: int | None = 60
    #: processes that make the drives and fit the repeats side by side (accelcal.evaluate.pool, one BLAS
    #: thread each); 1: everything in this process, one after another (the reference the tests compare with);
    #: None: :data:`AUTO_WORKERS` when a drive has to be simulated, else 1 (a pool's start-up costs more than it
    #: saves on cached drives: 14 s against 13 s, `make demo` on a fresh clone)
    workers: int | None = None
    #: sensor spec overrides (dotted TOML keys, ``demo --set``) applied to every drive's unit, validated by
    #: the caller (accelcal.commands.sensors.sensor_overrides); {}: the preset as shipped. Only the sensor's
    #: output depends on them: the cached reference paths and truths are shared with the run without
    sensor_overrides: dict = field(default_factory=dict)

    def validate(self) -> "DemoConfig":
        if self.duration is not None and not (self.duration > 0):
            raise BadInput(f"duration {self.duration!r} must be > 0 s", field="--duration")
        if self.out.exists() and not self.out.is_dir():
            raise BadInput(f"{str(self.out)!r} exists and is not a folder", field="--out")
        if isinstance(self.repeats, bool) or not isinstance(self.repeats, int) or self.repeats < 1:
            raise BadInput(f"repeats {self.repeats!r} must be an integer >= 1", field="--repeats")
        if not self.train:
            raise BadInput("no training scenario given", field="--train")
        if self.test in self.train:
            # repeat r draws every drive with seed + r: the test drive would be a training drive
            raise BadInput(f"test scenario {self.test!r} is also a training scenario; the demo tests on a "
                           "scenario it has not trained on", field="--test")
        check_method(self.online)
        if self.workers is not None and (isinstance(self.workers, bool) or not isinstance(self.workers, int)
                                         or self.workers < 1):
            raise BadInput(f"workers {self.workers!r} must be an integer >= 1", field="--workers")
        if self.first_order_epochs is not None and (isinstance(self.first_order_epochs, bool) or not isinstance(
                self.first_order_epochs, int) or self.first_order_epochs < 0):
            raise BadInput(f"first-order epochs {self.first_order_epochs!r} must be an integer >= 0 or none",
                           field="--first-order-epochs")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise BadInput(f"seed {self.seed!r} must be an integer >= 0", field="--seed")
        return self

    def seeds(self, repeat: int) -> dict:
        """The seed mapping of repeat ``repeat`` (0-based): one unit for the whole demo (``unit_seed``
        = ``seed``); every drive of the repeat has drive seed ``seed + 2 repeat`` (module docstring: why
        2) and its own default power-up (``accelcal.sim.seeds.default_power_up(scenario, seed)``,
        different per scenario and seed), so no drive recurs across repeats or between training and
        test; the initial weights use the same ``seed + 2 repeat``. The manoeuvres (slalom,
        accel-brake) drive the same path at every seed: their repeats differ in power-up, noise and
        temperature."""
        s = int(self.seed) + 2 * int(repeat)
        return {"unit_seed": int(self.seed), "drive_seed": s, "weights_seed": s}
