"""Tyre forces: a linear brush tyre with load-sensitive slip stiffness, realised through MuJoCo's soft friction.

A MuJoCo contact is a near-rigid constraint: with its default friction a braked wheel creeps
0.06 % at 0.6 g, where a real tyre slips a few per cent. Here each tyre keeps MuJoCo's contact
for the normal direction (a spring-damper, models/car.xml) and the friction cone (|F_t| <= mu F_z,
the Coulomb limit of the brush model), and its tangential softness is scheduled so that, below the
cone, the tyre force follows the linear brush model (Pacejka, *Tire and Vehicle Dynamics*, 3rd ed.,
2012, sec. 3.2, eqs. 3.9 and 3.12)::

    F_x = C(F_z) kappa,    kappa = (omega r - v_x) / |v_x|      longitudinal slip ratio
    F_y = C(F_z) tan(alpha),  tan(alpha) = -v_y / |v_x|          side slip

with one slip stiffness for both directions (an isotropic brush: the contact is a sphere, whose
friction MuJoCo treats alike in every tangent direction) and its load dependence from the Magic
Formula's cornering stiffness (Pacejka 2012, eq. 4.E25, camber terms dropped)::

    C(F_z) = p_Ky1 F_z0 sin(2 arctan(F_z / (p_Ky2 F_z0)))

The curve is concave: a pair of tyres loses stiffness when load moves from one to the other, which
is how lateral load transfer (set by the anti-roll bars, front-biased here) makes the car understeer.
A production car's understeer gradient (1-5 deg/g of road-wheel steer is the range usually quoted for
passenger cars, e.g. Gillespie, *Fundamentals of Vehicle Dynamics*, 1992, ch. 6; from memory, not
checked against the book) also comes from what this model has no parts for: roll steer, lateral
compliance steer and the aligning torque (Gillespie eqs. 6-23 to 6-41 add them to K). They are lumped
into an *effective axle cornering stiffness* (Gillespie's term): the rear tyres' stiffness is
multiplied by ``AXLE_FACTOR["r"]`` = 1.6 (it applies to their longitudinal stiffness too: the tyre is
isotropic).

How MuJoCo gives it: a contact's friction rows have the reference acceleration ``a_ref = -b v``
(MuJoCo documentation, Computation, "Soft constraints"; ``b`` from the pair's ``solreffriction`` in
the direct form ``(-0, -b dmax)``), i.e. at a steady slip velocity v a friction force ``(b / R) v``
with ``R`` the rows' regulariser (``MjData.efc_R``): a damper. Setting ``b = C(F_z) R / |v_x|`` turns
it into the brush tyre's ``C kappa``; ``F_z`` is the tyre's load over the last control period (its
``touch`` sensor, low-passed), and :class:`Schedule` writes ``b`` into the drive's model copy at
every control update (50 Hz), ramped over the period (accelcal.sim.vehicle.control). MuJoCo's elliptic cone
couples the rows, so the stiffness it realises is not exactly ``b / R``: measured (the force over
the slip velocity of the rear-left tyre), 0.64 of it on the 0.6 g stop and 0.45 sideways on
the skidpad. ``P_KY1 = 30`` (C / F_z = 25 per unit slip at the static 3.7 kN, the upper part of the
15-30 of passenger-car longitudinal slip stiffness) is chosen with that in mind; what the car shows
(tests/test_road_truth.py): 1.2 % slip of the braked encoder wheel at 0.6 g, slip angles of 1.7 deg
front and 1.0 deg rear at 0.37 g (realised cornering coefficients 12.7 and 20.7 per radian; 10-20
per radian is the passenger-car range, Pacejka 2012, sec. 1.2), understeer 2.0 deg/g. The same law
gives the force a first-order relaxation of rate ``b``; ``b`` is capped at ``B_MAX`` (a stable explicit
step) and ``|v_x|`` floored at the speed where the cap binds, so a car at rest is held (it creeps at
F / (B_MAX / R), millimetres per second on a grade).
"""
from __future__ import annotations

import math

import numpy as np

#: Magic Formula cornering-stiffness coefficients (Pacejka 2012, eq. 4.E25; the shape of a
#: passenger-car tyre's, cf. the 205/60R15 example tyre of Pacejka 2012, Appendix 3: p_Ky2 = 2.0,
#: F_z0 = 4000 N; p_Ky1 there -21.9, sign by axis convention, here 30 for MuJoCo's realised share).
P_KY1 = 30.0
P_KY2 = 2.0
F_Z0 = 4000.0
#: Effective axle cornering stiffness factors (module docstring), by the wheel name's first letter.
AXLE_FACTOR = {"f": 1.0, "r": 1.6}
#: Largest friction damping b (1/s): b dt = 0.5 at the 1 kHz physics step.
B_MAX = 500.0
#: Below this wheel speed (m/s) the slip ratio reported in a drive is taken against this speed
#: instead (the ratio is undefined at rest).
SLIP_SPEED_FLOOR = 1.0


def slip_stiffness(fz) -> np.ndarray:
    """C(F_z) in N per unit slip (eq. 4.E25 of Pacejka 2012 as in the module docstring); 0 off the ground."""
    fz = np.maximum(np.asarray(fz, dtype=float), 0.0)
    return P_KY1 * F_Z0 * np.sin(2.0 * np.arctan(fz / (P_KY2 * F_Z0)))


def slip_ratio(omega_r, v_x) -> np.ndarray:
    """kappa = (omega r - v_x) / max(|v_x|, SLIP_SPEED_FLOOR) (Pacejka 2012, eq. 2.8; floored at rest)."""
    v_x = np.asarray(v_x, dtype=float)
    return (np.asarray(omega_r, dtype=float) - v_x) / np.maximum(np.abs(v_x), SLIP_SPEED_FLOOR)


class Schedule:
    """The per-wheel friction damping of one dynamic drive (module docstring)."""

    def __init__(self, model, data, wheels=("fl", "fr", "rl", "rr"), load_sensors=None):
        self.model = model
        self.pairs = [model.pair(f"contact_{w}").id for w in wheels]
        self.geoms = [model.geom(f"{w}_tyre").id for w in wheels]
        self.factor = [AXLE_FACTOR[w[0]] for w in wheels]
        # MuJoCo divides a direct-form damping by the impedance's dmax (b = -solref[1] / dmax, as the
        # timeconst form's b = 2 / (dmax timeconst)): the value written is b dmax
        self.dmax = [float(model.pair_solimp[p, 1]) for p in self.pairs]
        self.R = [float("nan")] * len(wheels)
        self.read_regulariser(data)

    def read_regulariser(self, data) -> None:
        """R of each tyre's first friction row (rows: normal, then the tangents; MuJoCo, elliptic cones)."""
        for c in range(data.ncon):
            con = data.contact[c]
            for i, g in enumerate(self.geoms):
                if g in (con.geom1, con.geom2) and con.efc_address >= 0:
                    self.R[i] = float(data.efc_R[con.efc_address + 1])

    def target(self, speeds, loads) -> list[float]:
        """b = C(F_z) R / |v_x| per wheel (NaN where the tyre has no contact); ``speeds`` the wheels'
        forward speeds, ``loads`` their F_z."""
        out = []
        for i in range(len(self.pairs)):
            R = self.R[i]
            fz = loads[i] if loads[i] > 0.0 else 0.0
            # slip_stiffness() in scalar math: this runs 4 times per control update
            c = P_KY1 * F_Z0 * math.sin(2.0 * math.atan(fz / (P_KY2 * F_Z0))) * self.factor[i]
            v = abs(speeds[i])
            out.append(R if not math.isfinite(R) else (B_MAX if c * R >= B_MAX * v else c * R / v))
        return out

    def apply(self, b) -> None:
        """Write the friction damping ``b`` (per wheel; NaN keeps the model's) into the pairs.

        Scalar writes: four of them per sub-block are cheaper than numpy's fancy indexing."""
        sol = self.model.pair_solreffriction
        for pid, bi, dmax in zip(self.pairs, b, self.dmax):
            if bi == bi:
                sol[pid, 0] = 0.0
                sol[pid, 1] = -bi * dmax


def radial_spin(d_angle: np.ndarray, deflection: np.ndarray, rolling_radius: float, sag: float,
                kappa: float) -> np.ndarray:
    """The spin increments of a tyre whose effective rolling radius is r_eff = R - kappa * deflection, from
    those of the simulated one, which rolls on R_s - deflection / 2.

    MuJoCo puts a contact midway between the penetrating surfaces (checked on this car at rest: the
    rear-left contact lies 0.3095723 m = R_s - delta / 2 from the sphere's centre at delta = 18.395 mm),
    so the friction that rolls the sphere acts R_s - delta / 2 from its centre: the simulated wheel spins at omega = v (1 + slip) / (R_s - delta / 2)
    (measured by issue 27: slope -0.499 of the rolling radius on the deflection). A radial tyre's belt
    keeps its rolling radius far steadier, r_eff = R - kappa delta with kappa about 0.1
    (:data:`accelcal.sim.vehicle.car.DEFAULT_ROLLING_KAPPA`). Both radii are written about the static
    point (``rolling_radius`` r0 at ``sag`` delta0, the car's measured rolling radius), so the spin at
    rest and its slip are the simulator's and only the load swing's modulation changes:

        d_theta_tyre = d_theta (r0 - (delta - delta0) / 2) / (r0 - kappa (delta - delta0))

    ``d_angle`` (N,) spin increments over the steps whose mean deflection is ``deflection`` (N,);
    kappa = 0.5 returns them unchanged."""
    dd = np.asarray(deflection, dtype=float) - sag
    return np.asarray(d_angle, dtype=float) * (rolling_radius - 0.5 * dd) / (rolling_radius - kappa * dd)
