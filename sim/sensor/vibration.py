"""Named mount vibration profiles: a measured or published PSD per axis, its speed law and wheel orders.

A profile is a TOML file, ``sim/sensor/presets/vibration/NAME.toml`` (shipped, found like every
preset with :mod:`accelcal.core.resources`) or a path, named by ``[vibration] profile`` of a sensor
spec. It describes the acceleration of the sensor's mount in the nominal sensor frame (FLU), the
input of the part's chain (:func:`accelcal.sim.sensor.chain.simulate`), not its output::

    G_i(f, v) = scale * P_i(f) * (|v| / v_ref)^p           one-sided PSD, (m/s^2)^2/Hz
    w_ij(t)   = sqrt(2) r_ij (|v| / v_ref)^(p/2) sin(2 pi k_j s(t) / C + phi_ij)   wheel order k_j

``P_i`` is piecewise constant between ``band_edges_hz`` (``form = "bands"``: level ``psd_i[b]`` on
``[edge_b, edge_b+1)``) or a log-log interpolation of breakpoints (``form = "loglog"``: ``psd_i[b]``
at ``freq_hz[b]``, straight lines on log-log axes between them, as test standards such as ISO 16750-3
tabulate a PSD), zero outside. ``s(t)`` is the distance driven, ``C`` the wheel's rolling
circumference, so a wheel order's frequency ``k |v| / C`` follows the speed; ``r_ij`` its RMS at
``v_ref``.

Speed law: a power law in speed of the PSD level at a fixed frequency. For a linear vehicle on a road
whose displacement PSD is ``Phi(n) = Phi(n0) (n / n0)^-w`` (ISO 8608:2016, sec. 5 and annex C; ``w = 2``
for the classified roads), the temporal PSD at ``f = v n`` is ``Phi(f / v) / v``, so at a fixed ``f``
the level goes as ``v^(w - 1)``: ``p = w - 1 = 1`` (Cebon, *Handbook of Vehicle-Road Interaction*,
1999, ch. 2; the derivation is the change of variable ``n = f / v``). At a standstill it is zero:
idle engine vibration is not modelled.

The random part is Gaussian, synthesized at the ODR with the aliased, block-averaged PSD of the chain
(the same alias sum as the chain's flat random vibration, Oppenheim & Schafer, sec. 4.6), then scaled
by the speed law at each output block. Scaling a stationary process by a slowly varying envelope keeps
its PSD shape where the envelope's bandwidth (a speed that changes over seconds) is far below the
PSD's features (exact at a constant speed). Streams: ``"vibration_profile"`` (the random part) and
``"vibration_profile_phase"`` (the orders' phases), new names of the chain's noise draw, so they move
no other stream (:mod:`accelcal.sim.seeds`).
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from accelcal.core import resources
from accelcal.core.errors import BadInput, did_you_mean
from accelcal.sim.sensor import noise

AXES = ("x", "y", "z")
FORMS = ("bands", "loglog")
#: the largest speed exponent accepted: p = 1 is ISO 8608's road (module docstring); a road with
#: waviness w = 3 gives 2; beyond 4 a profile would put 16x the power at twice the speed
MAX_EXPONENT = 4.0
#: stream names below the chain's noise draw (``seeds.streams(rng, "noise")``)
STREAM, PHASE_STREAM = "vibration_profile", "vibration_profile_phase"


@dataclass(frozen=True)
class Profile:
    """A validated vibration profile (module docstring). SI: Hz, (m/s^2)^2/Hz one-sided, m/s, m."""

    name: str
    source: str
    form: str
    freq_hz: np.ndarray          # band edges (nb + 1) for "bands", breakpoints (nb) for "loglog"
    psd: np.ndarray              # (3, nb), scale applied
    v_ref: float
    exponent: float
    circumference_m: float
    orders: np.ndarray           # (no,)
    order_rms: np.ndarray        # (no, 3) m/s^2 at v_ref

    def psd_at(self, f: np.ndarray) -> np.ndarray:
        """``P_i(f)`` at ``v_ref``, (3, len(f)); zero outside the profile's span."""
        f = np.abs(np.asarray(f, dtype=float))
        out = np.zeros((3, f.size))
        edges = self.freq_hz
        if self.form == "bands":
            b = np.searchsorted(edges, f, side="right") - 1
            ok = (b >= 0) & (b < len(edges) - 1)
            out[:, ok] = self.psd[:, b[ok]]
            return out
        ok = (f >= edges[0]) & (f <= edges[-1])
        lf = np.log(np.where(ok, f, edges[0]))
        for i in range(3):
            pos = self.psd[i] > 0
            if not np.all(pos):            # a zero breakpoint: linear interpolation, no log
                out[i, ok] = np.interp(f[ok], edges, self.psd[i])
            else:
                out[i, ok] = np.exp(np.interp(lf[ok], np.log(edges), np.log(self.psd[i])))
        return out

    def band_power(self, lo: float, hi: float) -> np.ndarray:
        """Integral of ``P_i`` over ``[lo, hi]`` at ``v_ref``, (3,) (m/s^2)^2: exact for both forms
        (a power law integrates in closed form between breakpoints)."""
        e = self.freq_hz
        tot = np.zeros(3)
        if self.form == "bands":
            for b in range(len(e) - 1):
                w = max(0.0, min(hi, e[b + 1]) - max(lo, e[b]))
                tot += self.psd[:, b] * w
            return tot
        for b in range(len(e) - 1):
            a, c = max(lo, e[b]), min(hi, e[b + 1])
            if c <= a:
                continue
            for i in range(3):
                p0, p1 = self.psd[i, b], self.psd[i, b + 1]
                if p0 <= 0 or p1 <= 0:      # linear segment
                    s = (p1 - p0) / (e[b + 1] - e[b])
                    tot[i] += (p0 - s * e[b]) * (c - a) + 0.5 * s * (c * c - a * a)
                    continue
                k = math.log(p1 / p0) / math.log(e[b + 1] / e[b])
                if abs(k + 1) < 1e-12:
                    tot[i] += p0 * e[b] * math.log(c / a)
                else:
                    tot[i] += p0 * e[b] ** -k * (c ** (k + 1) - a ** (k + 1)) / (k + 1)
        return tot

    def speed_gain(self, v: np.ndarray) -> np.ndarray:
        """The PSD's factor ``(|v| / v_ref)^p`` (an RMS goes as its square root)."""
        return (np.abs(np.asarray(v, dtype=float)) / self.v_ref) ** self.exponent

    def to_dict(self) -> dict:
        return {"name": self.name, "source": self.source, "form": self.form, "freq_hz": self.freq_hz.tolist(),
                "psd": self.psd.tolist(), "v_ref_mps": self.v_ref, "speed_exponent": self.exponent,
                "wheel_circumference_m": self.circumference_m, "wheel_orders": self.orders.tolist(),
                "wheel_order_rms": self.order_rms.tolist()}


def shipped() -> dict[str, Path]:
    """``{name: path}`` of the shipped profiles (``sim/sensor/presets/vibration/*.toml``)."""
    return {p.stem: p for p in sorted((resources.data_dir("sensor") / "vibration").glob("*.toml"))}


def resolve(name_or_path: str, where: str, field: str = "key 'vibration.profile'") -> Path:
    """A shipped profile's name or a path to a profile file; BadInput naming the spec file and key."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or "/" in name_or_path:
        if not p.is_file():
            raise BadInput(f"vibration profile file {name_or_path!r} does not exist", source=where, field=field)
        return p
    names = shipped()
    if name_or_path not in names:
        raise BadInput(f"unknown vibration profile {name_or_path!r}{did_you_mean(name_or_path, names)} "
                       f"(profiles: {', '.join(names)}; or a path to a .toml file)", source=where, field=field)
    return names[name_or_path]


def load(name_or_path: str, where: str = "vibration profile") -> Profile:
    """Load and validate a profile; every problem is BadInput naming the profile file and the key."""
    path = resolve(str(name_or_path), where)
    src = resources.display_path(path) if path.parent.name == "vibration" else str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"not valid TOML ({exc})", source=src) from None
    return from_table(raw, src)


_KEYS = ("name", "description", "source", "fit_command", "form", "band_edges_hz", "freq_hz", "psd_x", "psd_y",
         "psd_z", "scale", "v_ref_mps", "speed_exponent", "wheel_circumference_m", "wheel_orders", "wheel_order_rms")


def from_table(raw: dict, src: str) -> Profile:
    """A profile from its TOML table (:func:`load`); ``src`` names it in errors."""
    def bad(key, msg):
        return BadInput(msg, source=src, field=f"key {key!r}")

    for k in raw:
        if k not in _KEYS:
            raise bad(k, f"unknown key{did_you_mean(k, _KEYS)}; a profile has: {', '.join(_KEYS)}")

    def num(key, v, lo=None, strict=False):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise bad(key, f"must be a finite number, got {v!r}")
        if lo is not None and (v <= lo if strict else v < lo):
            raise bad(key, f"must be {'>' if strict else '>='} {lo:g}, got {v!r}")
        return float(v)

    def nums(key, lo=None, strict=False):
        v = raw.get(key)
        if not isinstance(v, list) or not v:
            raise bad(key, f"must be a non-empty list of numbers, got {v!r}")
        return np.array([num(key, x, lo, strict) for x in v])

    form = raw.get("form", "bands")
    if form not in FORMS:
        raise bad("form", f"must be one of {', '.join(map(repr, FORMS))}, got {form!r}")
    fkey = "band_edges_hz" if form == "bands" else "freq_hz"
    freq = nums(fkey, 0.0, strict=form == "loglog")
    if np.any(np.diff(freq) <= 0) or len(freq) < 2:
        raise bad(fkey, f"must be at least 2 strictly increasing frequencies, got {freq.tolist()}")
    nb = len(freq) - 1 if form == "bands" else len(freq)
    psd = []
    for a in AXES:
        row = nums(f"psd_{a}", 0.0)
        if len(row) != nb:
            raise bad(f"psd_{a}", f"must have {nb} values (one per {'band' if form == 'bands' else 'breakpoint'} "
                                  f"of {fkey}), got {len(row)}")
        psd.append(row)
    scale = num("scale", raw.get("scale", 1.0), 0.0, strict=True)
    v_ref = num("v_ref_mps", raw.get("v_ref_mps", 15.0), 0.0, strict=True)
    p = num("speed_exponent", raw.get("speed_exponent", 1.0), 0.0)
    if p > MAX_EXPONENT:
        raise bad("speed_exponent", f"must be in [0, {MAX_EXPONENT:g}] (PSD ~ speed^p; ISO 8608 roads give 1), got {p!r}")
    circ = num("wheel_circumference_m", raw.get("wheel_circumference_m", 2.0), 0.0, strict=True)
    orders = np.array([num("wheel_orders", x, 0.0, strict=True) for x in raw.get("wheel_orders", [])])
    rms = raw.get("wheel_order_rms", [])
    if not isinstance(rms, list) or len(rms) != len(orders) or any(
            not isinstance(r, list) or len(r) != 3 for r in rms):
        raise bad("wheel_order_rms", f"must be one [x, y, z] per wheel order ({len(orders)}), got {rms!r}")
    order_rms = np.array([[num("wheel_order_rms", x, 0.0) for x in r] for r in rms]).reshape(len(orders), 3)
    name = raw.get("name", Path(src).stem)
    if not isinstance(name, str):
        raise bad("name", f"must be a string, got {name!r}")
    return Profile(name=name, source=src, form=form, freq_hz=freq, psd=np.array(psd) * scale, v_ref=v_ref,
                   exponent=p, circumference_m=circ, orders=orders, order_rms=order_rms)


# -- generation -----------------------------------------------------------------------------------
def aliased_psd(profile: Profile, m: int, fs_in: float, average: bool):
    """The two-sided PSD at the ODR (``fs_in / m``) of the profile's random part after the decimating
    average: ``sum_k G(f + k fs_out)/2 |H_box(f + k fs_out)|^2`` over the input band (no boxcar when the
    filter is off: plain sampling aliases). Returns ``f -> (3, len(f))`` for :func:`noise.psd_noise`."""
    fs_out = fs_in / m
    hi = min(float(profile.freq_hz[-1]), fs_in / 2)
    grid = np.linspace(0.0, fs_out / 2, 8193)
    tot = np.zeros((3, grid.size))
    for k in range(-int(math.ceil(hi / fs_out)) - 1, int(math.ceil(hi / fs_out)) + 2):
        fk = grid + k * fs_out
        inband = (np.abs(fk) <= hi) & (fk >= -fs_in / 2) & (fk < fs_in / 2)
        if not inband.any():
            continue
        g = noise.boxcar_gain2(np.abs(fk), m, fs_in) if average else 1.0
        tot += np.where(inband, profile.psd_at(fk) * g, 0.0) / 2.0

    def psd_out(fo):
        return np.stack([np.interp(fo, grid, tot[i]) for i in range(3)])
    return psd_out


def generate(profile: Profile, speed: np.ndarray | None, n: int, m: int, fs_in: float, average: bool,
             streams) -> np.ndarray:
    """(3, n) mount vibration at the ODR, block-averaged like the truth (module docstring).

    ``speed`` (N >= n m,) m/s at ``fs_in``, or None for a constant ``v_ref``. ``streams``: the chain's
    named noise streams (:func:`accelcal.sim.seeds.streams`)."""
    fs_out = fs_in / m
    if speed is None:
        v_blk = np.full(n, profile.v_ref)
        s_mid = profile.v_ref * (np.arange(n) * m + (m - 1) / 2.0) / fs_in
    else:
        v = np.abs(np.asarray(speed, dtype=float)[: n * m])
        v_blk = v.reshape(n, m).mean(axis=1) if average else v[m - 1::m]
        dist = np.concatenate([[0.0], np.cumsum(v[:-1])]) / fs_in      # left-rectangle distance, m
        s_mid = (dist.reshape(n, m).mean(axis=1) if average else dist[m - 1::m])
    amp = np.sqrt(profile.speed_gain(v_blk))
    out = noise.psd_noise(aliased_psd(profile, m, fs_in, average), n, fs_out, 3, streams(STREAM))
    if len(profile.orders):
        phases = streams(PHASE_STREAM).uniform(0, 2 * math.pi, (len(profile.orders), 3))
        for j, k in enumerate(profile.orders):
            freq = k * v_blk / profile.circumference_m
            w = np.pi * freq / fs_in
            # the block average of a sine at its (slowly varying) frequency: the Dirichlet kernel
            with np.errstate(invalid="ignore", divide="ignore"):
                d = np.where(np.abs(np.sin(w)) < 1e-12, 1.0, np.sin(m * w) / (m * np.sin(w))) if average else 1.0
            arg = 2 * math.pi * k * s_mid / profile.circumference_m
            out += (math.sqrt(2.0) * profile.order_rms[j][:, None] * d) * np.sin(arg[None, :] + phases[j][:, None])
    return out * amp[None, :]


def block_power(profile: Profile, lo: float, hi: float, speed: np.ndarray | None, n: int, m: int,
                average: bool) -> np.ndarray:
    """(3, n) the profile's power in ``[lo, hi]`` at each output block (the rectification input,
    :class:`accelcal.sim.sensor.spec.RectificationSpec`): band integral and in-band orders times the
    speed law."""
    if speed is None:
        v_blk = np.full(n, profile.v_ref)
    else:
        v = np.abs(np.asarray(speed, dtype=float)[: n * m])
        v_blk = v.reshape(n, m).mean(axis=1) if average else v[m - 1::m]
    p = profile.band_power(lo, hi)[:, None] * np.ones(n)[None, :]
    for j, k in enumerate(profile.orders):
        f = k * v_blk / profile.circumference_m
        p = p + np.where((f >= lo) & (f <= hi), 1.0, 0.0)[None, :] * (profile.order_rms[j] ** 2)[:, None]
    return p * profile.speed_gain(v_blk)[None, :]
