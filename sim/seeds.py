"""The seed tree: which integer drives which random stream, for every drive, Allan run and sweep.

A *unit* is one manufactured part; a *drive* is one power cycle of it on one scenario::

    unit_seed ──> manufacturing draw: fixed bias, scale, nonlinearity, cross-axis, mounting,
    │             temperature coefficients (sensor_unit.draw_unit)
    ├─ power_up ──> turn-on bias of that power cycle (sensor_unit.power_up)
    ├─ (scenario, seed, power_up) ──> noise streams (white, Gauss-Markov, 1/f, random walk,
    │                                 vibration) and the temperature profile of that drive
    ├─ gyro: the same three levels on their own tags (gyro_unit_rng, gyro_power_up_rng,
    │        gyro_noise_rng), so adding or changing the gyro leaves every accelerometer stream,
    │        and so every a_raw byte, as it was
    └─ temperature sensor: the unit's offset (temp_sensor_unit_rng) and each drive's reading
       noise (temp_sensor_noise_rng) on their own tags, for the same reason

Each stream is ``SeedSequence([TAG, unit_seed, ...])`` with its own tag, so no two streams
share entropy, and two drives share noise only when unit, scenario, seed and power-up are all
equal. The same ``unit_seed`` gives the same unit in ``accelcal drive``, ``accelcal allan``,
``accelcal stress`` and the Python API. ``power_up`` defaults to a number derived from the
scenario and the seed (:func:`default_power_up`): a new drive is a new power cycle unless
the user asks for the same one. The drive metadata records all of it (``meta["seeds"]``).

**Named streams.** Below each of those roots, one draw (a unit's manufacture, a drive's noise, ...)
hands each of its terms a stream by *name* (:class:`Streams`, :func:`streams`), not by position:
``streams(rng, "unit")("tc_bias")``. The names of the terms that existed when the scheme changed map
to exactly the child they had (:data:`LEGACY`: the old ``rng.spawn(10)``, then ``spawn(8)`` of the
last child), so every drive written before is reproduced bit for bit. Any other name gets a child
derived from the name alone, ``SeedSequence(entropy, spawn_key=root.spawn_key + (name_key(name),))``
with :func:`name_key` a stable 32-bit hash with the high bit set (never a legacy position). So a
new term takes its own stream and moves no other; its author picks a new name, and adds nothing
to :data:`LEGACY` (frozen: an entry there is the history of a stream, not a registry).
"""
from __future__ import annotations

import hashlib
from collections.abc import Mapping

import numpy as np

#: Version of this scheme, recorded in the drive metadata: a change of the tree is a new number.
SCHEME = "accelcal-seeds-1"

# One tag per stream (arbitrary distinct 32-bit constants; never reuse one for another stream).
_UNIT, _POWER_UP, _NOISE, _TEMPERATURE, _DEFAULT_POWER_UP = 0x554E4954, 0x50555550, 0x4E4F4953, 0x54454D50, 0x44505550
_GYRO_UNIT, _GYRO_POWER_UP, _GYRO_NOISE = 0x47554E54, 0x47505550, 0x474E4F49
_TEMP_SENSOR_UNIT, _TEMP_SENSOR_NOISE = 0x54535554, 0x54534E4F   # "TSUT", "TSNO"
_AMBIENT = 0x414D4249   # "AMBI"
_ROLLING = 0x524F4C4C   # "ROLL"


def scenario_key(scenario: str) -> int:
    """A stable 32-bit integer for a scenario name (sha256, not Python's salted ``hash``)."""
    return int.from_bytes(hashlib.sha256(str(scenario).encode()).digest()[:4], "little")


def unit_rng(unit_seed: int) -> np.random.Generator:
    """The manufacturing draw of unit ``unit_seed``."""
    return np.random.default_rng(np.random.SeedSequence([_UNIT, int(unit_seed)]))


def default_power_up(scenario: str, seed: int) -> int:
    """The power cycle a drive gets when none is given: derived from (scenario, seed), so
    drives of different scenarios or seeds are different power cycles of the unit."""
    ss = np.random.SeedSequence([_DEFAULT_POWER_UP, scenario_key(scenario), int(seed)])
    return int(ss.generate_state(1, np.uint32)[0])


def power_up_rng(unit_seed: int, power_up: int) -> np.random.Generator:
    """The turn-on bias of power cycle ``power_up`` of unit ``unit_seed``."""
    return np.random.default_rng(np.random.SeedSequence([_POWER_UP, int(unit_seed), int(power_up)]))


def noise_rng(unit_seed: int, scenario: str, seed: int, power_up: int) -> np.random.Generator:
    """The noise streams of one drive (the sensor draws each noise term on its named stream below it)."""
    return np.random.default_rng(np.random.SeedSequence(
        [_NOISE, int(unit_seed), scenario_key(scenario), int(seed), int(power_up)]))


def temperature_rng(unit_seed: int, scenario: str, seed: int, power_up: int) -> np.random.Generator:
    """The temperature profile of one drive (cabin start, warm-up, fluctuation)."""
    return np.random.default_rng(np.random.SeedSequence(
        [_TEMPERATURE, int(unit_seed), scenario_key(scenario), int(seed), int(power_up)]))


def gyro_unit_rng(unit_seed: int) -> np.random.Generator:
    """The manufacturing draw of unit ``unit_seed``'s gyroscope."""
    return np.random.default_rng(np.random.SeedSequence([_GYRO_UNIT, int(unit_seed)]))


def gyro_power_up_rng(unit_seed: int, power_up: int) -> np.random.Generator:
    """The gyro's turn-on bias of power cycle ``power_up`` of unit ``unit_seed``."""
    return np.random.default_rng(np.random.SeedSequence([_GYRO_POWER_UP, int(unit_seed), int(power_up)]))


def gyro_noise_rng(unit_seed: int, scenario: str, seed: int, power_up: int) -> np.random.Generator:
    """The gyro's noise streams of one drive."""
    return np.random.default_rng(np.random.SeedSequence(
        [_GYRO_NOISE, int(unit_seed), scenario_key(scenario), int(seed), int(power_up)]))


def temp_sensor_unit_rng(unit_seed: int) -> np.random.Generator:
    """The manufacturing draw of unit ``unit_seed``'s temperature sensor (its offset)."""
    return np.random.default_rng(np.random.SeedSequence([_TEMP_SENSOR_UNIT, int(unit_seed)]))


def ambient_rng(unit_seed: int, power_up: int) -> np.random.Generator:
    """The day's ambient temperature at power cycle ``power_up`` of unit ``unit_seed``: every drive of
    one power-up shares it (:class:`accelcal.sim.pipeline.TemperatureProfile`, ``ambient_spread_c``)."""
    return np.random.default_rng(np.random.SeedSequence([_AMBIENT, int(unit_seed), int(power_up)]))


def rolling_radius_rng(scenario: str, seed: int, power_up: int) -> np.random.Generator:
    """The car's rolling-radius error in one drive (tyre pressure, wear and load of the day): the
    car's, not the sensor unit's, so it does not depend on the unit seed."""
    return np.random.default_rng(np.random.SeedSequence([_ROLLING, scenario_key(scenario), int(seed), int(power_up)]))


def temp_sensor_noise_rng(unit_seed: int, scenario: str, seed: int, power_up: int) -> np.random.Generator:
    """The temperature sensor's reading noise in one drive."""
    return np.random.default_rng(np.random.SeedSequence(
        [_TEMP_SENSOR_NOISE, int(unit_seed), scenario_key(scenario), int(seed), int(power_up)]))


def record(unit_seed: int, scenario: str, seed: int, power_up: int) -> dict:
    """What the drive metadata stores under ``"seeds"``: enough to rebuild every stream."""
    return {"scheme": SCHEME, "unit_seed": int(unit_seed), "scenario": str(scenario),
            "scenario_key": scenario_key(scenario), "seed": int(seed), "power_up": int(power_up)}


# -- named streams ---------------------------------------------------------------------------------
#: draw -> (width, {name: position}) of the streams handed out by position before names (FROZEN: the
#: layout every earlier drive was drawn with; never add a name). ``width``: the children the old code
#: spawned from the root at once (``rng.spawn(width)``), so a root used for a second draw still moves
#: on as it did; a position ``(i, j)`` is child ``j`` of child ``i``; ``()`` is the root generator
#: itself (the draws that used it directly, without spawning).
LEGACY: dict[str, tuple[int, dict[str, tuple[int, ...]]]] = {
    # sensor.unit.draw_unit: spawn(10); the 10th child's spawn(8) for the terms added later (8th spare)
    "unit": (10, {"bias": (0,), "turn_on": (1,), "scale": (2,), "k2": (3,), "k3": (4,), "cross": (5,),
                  "mounting": (6,), "tc_bias": (7,), "tc_scale": (8,),
                  "tc_bias2": (9, 0), "tc_scale2": (9, 1), "hyst": (9, 2), "vre": (9, 3), "k_ip": (9, 4),
                  "k_io": (9, 5), "micro": (9, 6)}),
    "power_up": (0, {"turn_on": ()}),                       # sensor.unit.power_up
    "gyro_unit": (8, {"bias": (0,), "scale": (1,), "cross": (2,), "g_sens": (3,), "tc_bias": (4,),
                      "tc_scale": (5,)}),                    # sensor.unit.draw_gyro: spawn(8)
    "gyro_power_up": (0, {"turn_on": ()}),                  # sensor.unit.gyro_power_up
    "temp_sensor_unit": (4, {"offset": (0,)}),              # sensor.unit.draw_temp_sensor: spawn(4)
    # sensor.chain.simulate: spawn(8)
    "noise": (8, {"white": (0,), "gauss_markov": (1,), "flicker": (2,), "random_walk": (3,), "vibration": (4,),
                  "engine_phase": (5,)}),
    "gyro_noise": (4, {"white": (0,), "flicker": (1,), "random_walk": (2,)}),   # sensor.chain.simulate_gyro
    "temp_sensor_noise": (0, {"noise": ()}),                # sensor.thermal.read_temperature
}

#: the bit a name's key always has and a legacy position never does (positions are small counts)
NAME_BIT = 0x80000000


def name_key(name: str) -> int:
    """A stable 32-bit key for a stream name (sha256, not Python's salted ``hash``), high bit set."""
    return int.from_bytes(hashlib.sha256(str(name).encode()).digest()[:4], "little") | NAME_BIT


class Streams:
    """The named random streams of one draw below the generator ``rng`` (module docstring).

    ``streams(name)`` returns that name's generator: a legacy name's old child, any other name a
    child keyed by :func:`name_key`. Each name is handed out once per draw (two terms sharing a
    stream would be correlated), and a generator is built only when asked for, so a term that is
    switched off costs nothing and moves nothing."""

    def __init__(self, rng: np.random.Generator, legacy: Mapping[str, tuple[int, ...]] | None = None,
                 width: int = 0):
        self._rng = rng
        self._ss = rng.bit_generator.seed_seq
        self._legacy = dict(legacy or {})
        # the children the positional code spawned: a root reused for another draw moves on as it did
        self._base = self._ss.n_children_spawned
        if width:
            self._ss.spawn(width)
        self._given: set[str] = set()

    def key(self, name: str) -> tuple[int, ...]:
        """The spawn key of ``name``'s stream below the root (``()`` for the root itself)."""
        if name in self._legacy:
            pos = self._legacy[name]
            return self._ss.spawn_key + (self._base + pos[0],) + pos[1:] if pos else ()
        # a new name: keyed by the name alone (and by the draw's position when the root is reused)
        return self._ss.spawn_key + (name_key(name),) + ((self._base,) if self._base else ())

    def __call__(self, name: str) -> np.random.Generator:
        if name in self._given:
            raise ValueError(f"random stream {name!r} was already handed out in this draw")
        self._given.add(name)
        if self._legacy.get(name) == ():
            return self._rng
        ss = np.random.SeedSequence(self._ss.entropy, spawn_key=self.key(name), pool_size=self._ss.pool_size)
        return np.random.Generator(type(self._rng.bit_generator)(ss))


def streams(rng: np.random.Generator, draw: str) -> Streams:
    """The named streams of ``draw`` (a key of :data:`LEGACY`: ``"unit"``, ``"noise"``, ...) below ``rng``;
    a draw that is not in :data:`LEGACY` has no legacy names (every name keyed by itself)."""
    width, names = LEGACY.get(draw, (0, {}))
    return Streams(rng, names, width)
