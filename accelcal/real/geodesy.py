"""WGS-84 geodesy and rotations for a real drive's pose: geodetic coordinates from ECEF, normal
gravity at a position, the local east-north-up frame, Hamilton quaternions, and the fused pose's
specific force ``f_ref`` (a reference, never truth).

Constants and equations: NIMA TR8350.2, "Department of Defense World Geodetic System 1984", 3rd
ed. (2000), and its successor NGA.STND.0036_1.0.0_WGS84 (2014), which keeps the same defining
parameters:

* a = 6378137 m, 1/f = 298.257223563, omega_E = 7.292115e-5 rad/s, GM = 3.986004418e14 m^3/s^2
  (TR8350.2 table 3.1), b = 6356752.3142 m (table 3.3);
* normal gravity on the ellipsoid, Somigliana's closed form (TR8350.2 eq. 4-1):
  gamma = gamma_e (1 + k sin^2 phi) / sqrt(1 - e^2 sin^2 phi), gamma_e = 9.7803253359 m/s^2,
  k = 0.00193185265241 (table 3.4);
* above the ellipsoid, the second-order Taylor series in the height h (TR8350.2 eq. 4-3):
  gamma_h = gamma [1 - 2/a (1 + f + m - 2 f sin^2 phi) h + 3 h^2 / a^2], m = omega^2 a^2 b / GM.
  Normal gravity already holds the centrifugal part of the Earth's rotation; it points along
  the ellipsoid normal (down), to within the deflection of the normal that the series neglects.

Specific force in the Earth-fixed frame (Titterton & Weston, "Strapdown Inertial Navigation
Technology", 2nd ed., 2004, eq. 3.30, ECEF mechanisation): dv/dt = f - 2 Omega x v + g, g the
normal gravity vector; hence f = dv/dt + 2 Omega x v - g = dv/dt + 2 Omega x v + gamma up.
"""
from __future__ import annotations

import numpy as np

A = 6378137.0
INV_F = 298.257223563
F = 1.0 / INV_F
E2 = F * (2.0 - F)
B = 6356752.3142
OMEGA_E = 7.292115e-5
GM = 3.986004418e14
GAMMA_E = 9.7803253359
K_SOMIGLIANA = 0.00193185265241
OMEGA_VEC = np.array([0.0, 0.0, OMEGA_E])
#: drive frame forward-left-up from the device's forward-right-down (comma2k19): y and z negated
FRD_TO_FLU = np.array([1.0, -1.0, -1.0])


def geodetic(p: np.ndarray, iterations: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(latitude rad, longitude rad, ellipsoidal height m) of ECEF points ``p`` (n, 3): the fixed
    point iteration of Bowring's form (Heiskanen & Moritz, "Physical Geodesy", 1967, sec. 5-3);
    six passes converge below a micrometre at road heights (each pass gains ~ e^2 in lat)."""
    p = np.asarray(p, dtype=np.float64)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    lon = np.arctan2(y, x)
    r = np.hypot(x, y)
    lat = np.arctan2(z, r * (1.0 - E2))
    h = np.zeros_like(r)
    for _ in range(iterations):
        n = A / np.sqrt(1.0 - E2 * np.sin(lat) ** 2)
        h = r / np.cos(lat) - n
        lat = np.arctan2(z, r * (1.0 - E2 * n / (n + h)))
    n = A / np.sqrt(1.0 - E2 * np.sin(lat) ** 2)
    h = r / np.cos(lat) - n
    return lat, lon, h


def normal_gravity(lat: np.ndarray, h: np.ndarray) -> np.ndarray:
    """WGS-84 normal gravity magnitude (m/s^2) at geodetic latitude ``lat`` (rad) and height ``h``
    (m): Somigliana on the ellipsoid (TR8350.2 eq. 4-1) times the height series (eq. 4-3)."""
    s2 = np.sin(lat) ** 2
    gamma = GAMMA_E * (1.0 + K_SOMIGLIANA * s2) / np.sqrt(1.0 - E2 * s2)
    m = OMEGA_E ** 2 * A ** 2 * B / GM
    return gamma * (1.0 - 2.0 / A * (1.0 + F + m - 2.0 * F * s2) * h + 3.0 * h ** 2 / A ** 2)


def enu_matrix(lat: float, lon: float) -> np.ndarray:
    """Rows: the east, north and up unit vectors in ECEF at (lat, lon) (rad): ``R @ v_ecef`` is v in ENU."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def up_vectors(lat: np.ndarray, lon: np.ndarray) -> np.ndarray:
    """The ellipsoid normal (up) in ECEF at each (lat, lon), (n, 3)."""
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of Hamilton quaternions [w, x, y, z] (normalised first): ``R(q) v``
    is the sandwich q v q* (Kuipers, "Quaternions and Rotation Sequences", 1999, eq. 5.11)."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


def ecef_to_device(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """ECEF vectors ``v`` (n, 3) in the device frame of comma2k19's ``frame_orientations`` ``q``:
    q* v q, i.e. R(q)^T v. Measured on the example segment: the other order (q v q*) puts gravity on
    the device's x and y (|mean f_x| of several m/s^2 on a level road); this one reads -9.8 on "down"."""
    return np.einsum("nji,nj->ni", quat_matrix(q), v)


def device_to_enu_euler(q: np.ndarray, r_enu: np.ndarray, flip=FRD_TO_FLU) -> np.ndarray:
    """(n, 3) yaw, pitch, roll (rad; Z-Y-X Euler angles: yaw about up from east, counter-clockwise) of
    the device's forward-left-up frame in the local ENU frame whose rows are ``r_enu`` (:func:`enu_matrix`).
    The device's own axes are ``flip`` times the drive's (FRD -> FLU: y, z negated)."""
    r_ecef_dev = quat_matrix(q) * np.asarray(flip)[None, None, :]      # columns: the FLU axes in ECEF
    r = np.einsum("ij,njk->nik", r_enu, r_ecef_dev)
    yaw = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    pitch = -np.arcsin(np.clip(r[:, 2, 0], -1.0, 1.0))
    roll = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    return np.stack([yaw, pitch, roll], axis=1)


def central_derivative(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """dy/dt by second-order central differences on a non-uniform grid (one-sided at the ends):
    ``numpy.gradient`` with the sample times (Fornberg 1988's three-point weights)."""
    return np.gradient(np.asarray(y, dtype=np.float64), np.asarray(t, dtype=np.float64), axis=0)


def specific_force_ecef(t: np.ndarray, p: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The specific force (m/s^2, ECEF) of a body at ECEF positions ``p`` moving at ECEF velocities
    ``v`` at times ``t``: dv/dt + 2 Omega x v + gamma(lat, h) up (module docstring)."""
    lat, lon, h = geodetic(p)
    acc = central_derivative(t, v)
    coriolis = 2.0 * np.cross(OMEGA_VEC, v)
    return acc + coriolis + normal_gravity(lat, h)[:, None] * up_vectors(lat, lon)
