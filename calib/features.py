"""Network inputs built from a drive, and their [-1, 1] normalization.

The ``paper`` feature set is the paper's dynamic model (eq. 14),
a_e(k) = f(n(k), a_o(k), a_o(k-1)): an assumed white-noise input n(k) (drawn
from an explicit seed, standard normal), the raw output a_o(k) and its previous
sample a_o(k-1) of each calibrated axis. Other sets add tapped delays on any of
the three raw axes, the sensor temperature and (optionally) the angular rates: the gyro's
output ``w_raw_*`` (a drive of a part without a gyro is refused: its ``w_true_*`` is truth).

Feature strings: a preset name (``xyz``, ``paper``, ``taps``, ``full``, ``full+gyro``)
or a custom list ``"x:0,1,2;y:0;z:0;temp;gyro;noise"`` (delays in samples).

The first samples of a drive have no history: delayed inputs repeat the first
sample (edge padding), so every row of a drive gets a prediction.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from accelcal.core.errors import BadInput, did_you_mean
from accelcal.core.vocab import AXES

PRESETS = {
    "xyz": "a_o(k) of all three axes: the linear calibration's own inputs (the plain command's default)",
    "paper": "n(k), a_o(k), a_o(k-1) of each calibrated axis (paper eq. 14)",
    "taps": "a_o(k), a_o(k-1) of all three axes (cross-axis terms for misalignment)",
    "full": "a_o(k), a_o(k-1) of all three axes and the sensor temperature",
    "full+gyro": "'full' plus the three angular rates of the part's gyro (w_raw_*; a part without a gyro is refused)",
}


#: the plain ``accelcal calibrate``'s inputs and axes, chosen by measurement (benchmarks/defaults.py, issue 37:
#: 12 train/test pairs of every shipped preset x 5 weight seeds): with the paper's own (``paper``, ``--axes x``:
#: a_o(k), a_o(k-1) of x alone) LM made 2 of 11 rows worse than raw (iim42652 slalom -> merge 0.196 against raw
#: 0.104: the slalom never moves x, and x alone cannot tell the merge's x from a misalignment), where the three
#: current axes put it on the linear calibration's inputs, which it then never does much worse than (LM / fir
#: 95th percentile 1.04). The Python API keeps the paper's defaults (``calibrate(features="paper", axes="x")``,
#: the reference implementation of the method); ``calibrate(train, features=PLAIN_FEATURES, axes=PLAIN_AXES)``
#: is the plain command.
PLAIN_FEATURES = "xyz"
PLAIN_AXES = "xyz"


@dataclass(frozen=True)
class FeatureSpec:
    """Which inputs the network sees. ``taps`` maps an axis to its delays in samples."""

    name: str
    taps: dict[str, tuple[int, ...]] = field(default_factory=dict)
    noise: bool = False
    noise_seed: int = 0
    temperature: bool = False
    gyro: bool = False

    def __post_init__(self):
        for a, lags in self.taps.items():
            if a not in AXES:
                raise BadInput(f"feature axis {a!r} is not one of x, y, z", field="--features")
            if not lags or any((not isinstance(k, int)) or k < 0 or k > 1000 for k in lags):
                raise BadInput(f"delays for axis {a!r} must be integers in [0, 1000], got {lags!r}",
                               field="--features")
        if not (self.taps or self.noise or self.temperature or self.gyro):
            raise BadInput(f"feature set {self.name!r} has no inputs", field="--features")

    @property
    def columns(self) -> list[str]:
        """Human-readable input names in matrix order."""
        cols = ["n(k)"] if self.noise else []
        for a in AXES:
            for k in self.taps.get(a, ()):
                cols.append(f"a_raw_{a}(k-{k})" if k else f"a_raw_{a}(k)")
        if self.temperature:
            cols.append("temp")
        if self.gyro:
            cols += [f"w_{a}" for a in AXES]
        return cols

    @property
    def n_inputs(self) -> int:
        return len(self.columns)

    @property
    def max_delay(self) -> int:
        return max((max(v) for v in self.taps.values()), default=0)

    def required_columns(self, drive=None) -> list[str]:
        cols = [f"a_raw_{a}" for a in AXES if a in self.taps]
        if self.temperature:
            cols.append("temp")
        if self.gyro:
            cols += gyro_columns(drive, self.name)
        return cols

    def to_dict(self) -> dict:
        return {"name": self.name, "taps": {a: list(v) for a, v in self.taps.items()},
                "noise": self.noise, "noise_seed": int(self.noise_seed),
                "temperature": self.temperature, "gyro": self.gyro}

    @classmethod
    def from_dict(cls, d: dict) -> "FeatureSpec":
        try:
            return cls(name=str(d["name"]), taps={str(a): tuple(int(k) for k in v) for a, v in d["taps"].items()},
                       noise=bool(d["noise"]), noise_seed=int(d["noise_seed"]),
                       temperature=bool(d["temperature"]), gyro=bool(d["gyro"]))
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise BadInput(f"feature spec is malformed ({type(exc).__name__}: {exc})", field="feature_spec") from None

    def matrix(self, drive) -> np.ndarray:
        """Inputs (n, n_inputs) for every row of ``drive`` (raw, not normalized)."""
        n = drive.n
        for c in self.required_columns(drive):
            if c not in drive:
                raise BadInput(f"feature set {self.name!r} needs column {c!r}, which the drive lacks",
                               source=str(drive.path or "drive"), field=f"column {c!r}")
        parts = []
        if self.noise:
            rng = np.random.default_rng(np.random.SeedSequence(self.noise_seed))
            parts.append(rng.standard_normal(n))
        for a in AXES:
            if a not in self.taps:
                continue
            col = np.asarray(drive[f"a_raw_{a}"], dtype=np.float64)
            for k in self.taps[a]:
                parts.append(delay(col, k))
        if self.temperature:
            parts.append(np.asarray(drive["temp"], dtype=np.float64))
        if self.gyro:
            parts += [np.asarray(drive[c], dtype=np.float64) for c in gyro_columns(drive, self.name)]
        return np.stack(parts, axis=1)


def gyro_columns(drive=None, name: str = "gyro") -> list[str]:
    """The rate columns the gyro inputs read: the gyro's output ``w_raw_*``, what a real car's IMU gives
    the calibrator. A drive without them (a part with no gyro) is bad input: the true rate ``w_true_*``
    is the simulator's truth, which no calibrator may read (issue 37: the feature set silently read it).
    ``name``: the feature set, for the message."""
    cols = [f"w_raw_{a}" for a in AXES]
    if drive is not None and not all(c in drive for c in cols):
        sensor = drive.record.sensor
        part = f"the {sensor.name} preset" if sensor is not None and sensor.name else "its part"
        raise BadInput(no_gyro(name, f"this drive has none ({part} has no gyro)"), field="--features",
                       source=str(drive.path) if getattr(drive, "path", None) else None)
    return cols


def no_gyro(name: str, why: str, field: str | None = "--features") -> str:
    """The one line that refuses feature set ``name`` reading the gyro where ``why`` says there is none
    (``field``: the flag or key the set was given by, for the hint)."""
    full = f"{field} full" if field and field.startswith("--") else "'full'"
    return (f"the feature set {name!r} reads the gyro ({', '.join(f'w_raw_{a}' for a in AXES)}), and {why}: "
            f"use a feature set without it (e.g. {full})")


def check_part(spec: "FeatureSpec", *, has_gyro: bool, part: str, source: str | None = None,
               field: str | None = "--features") -> None:
    """BadInput when ``spec`` needs a sensor the part (``part``, e.g. ``"the paper preset"``) lacks: for
    commands that simulate the drives (demo, stress, ladder), before anything is simulated; a drive in
    hand is checked by :func:`gyro_columns` itself."""
    if spec.gyro and not has_gyro:
        raise BadInput(no_gyro(spec.name, f"{part} has no gyro", field), source=source, field=field)


def delay(col: np.ndarray, k: int) -> np.ndarray:
    """``col`` delayed by ``k`` samples, the first ``k`` rows repeating the first sample."""
    if k == 0:
        return col.copy()
    if k >= len(col):
        return np.full_like(col, col[0])
    return np.concatenate([np.full(k, col[0]), col[:-k]])


def resolve(features: "str | FeatureSpec | dict", axes: tuple[str, ...], seed: int = 0) -> FeatureSpec:
    """Turn a preset name, custom string or dict into a :class:`FeatureSpec` for ``axes``."""
    if isinstance(features, FeatureSpec):
        return features
    if isinstance(features, dict):
        return FeatureSpec.from_dict(features)
    if not isinstance(features, str) or not features.strip():
        raise BadInput(f"feature set {features!r} is not a name or a spec string", field="--features")
    name = features.strip()
    if name == "paper":
        return FeatureSpec("paper", {a: (0, 1) for a in axes}, noise=True, noise_seed=seed)
    if name == "xyz":
        return FeatureSpec("xyz", {a: (0,) for a in AXES})
    if name == "taps":
        return FeatureSpec("taps", {a: (0, 1) for a in AXES})
    if name == "full":
        return FeatureSpec("full", {a: (0, 1) for a in AXES}, temperature=True)
    if name == "full+gyro":
        return FeatureSpec("full+gyro", {a: (0, 1) for a in AXES}, temperature=True, gyro=True)
    taps: dict[str, tuple[int, ...]] = {}
    noise = temperature = gyro = False
    for part in filter(None, (s.strip() for s in name.split(";"))):
        if part == "noise":
            noise = True
        elif part == "temp":
            temperature = True
        elif part == "gyro":
            gyro = True
        elif ":" in part and part.split(":", 1)[0].strip() in AXES:
            a, lags = (s.strip() for s in part.split(":", 1))
            try:
                taps[a] = tuple(int(v) for v in lags.split(",") if v.strip())
            except ValueError:
                raise BadInput(f"delays {lags!r} for axis {a!r} are not integers", field="--features") from None
        else:
            hint = did_you_mean(part, [*PRESETS, "noise", "temp", "gyro"])
            raise BadInput(f"unknown feature set or term {part!r}{hint} (presets: {', '.join(PRESETS)}; custom: "
                           "'x:0,1;y:0;z:0;temp;gyro;noise')", field="--features")
    return FeatureSpec(name, taps, noise=noise, noise_seed=seed, temperature=temperature, gyro=gyro)


@dataclass(frozen=True)
class MinMax:
    """Affine map of each column to [-1, 1] (MATLAB ``mapminmax``), fitted on training data only."""

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray) -> "MinMax":
        lo, hi = X.min(axis=0), X.max(axis=0)
        # A constant column maps to 0 rather than dividing by zero.
        span = hi - lo
        lo, hi = np.where(span > 0, lo, lo - 1.0), np.where(span > 0, hi, hi + 1.0)
        return cls(lo.astype(np.float64), hi.astype(np.float64))

    def forward(self, X: np.ndarray) -> np.ndarray:
        return 2.0 * (X - self.lo) / (self.hi - self.lo) - 1.0

    def inverse(self, Z: np.ndarray) -> np.ndarray:
        return (Z + 1.0) * 0.5 * (self.hi - self.lo) + self.lo
