"""``huber``: a robust affine calibration of the three raw axes, a_cal = C a_raw + d, per calibrated
axis, by iteratively reweighted least squares with Huber's weights.

Huber's M-estimator (P. J. Huber, "Robust estimation of a location parameter", Ann. Math. Statist. 35,
1964) minimizes sum rho(r_i / s) with rho quadratic within k and linear beyond; IRLS solves it as
weighted least squares with w_i = min(1, k / |r_i / s|) (Holland & Welsch, "Robust regression using
iteratively reweighted least-squares", Commun. Statist. A6, 1977). k = 1.345 gives 95 % efficiency at
the normal; the scale s is the normalized median absolute deviation of the residuals, MAD / 0.6745
(the normal's MAD, from memory of the usual constant 0.6745 = Phi^-1(0.75)). A pothole spike or a
clipped sample weighs less than in the plain least squares of the ``linear`` built-in.

The accelcal plugin contract (accelcal.calib.plugin): name, title, inputs, fit(data) -> params,
predict(params, X), and the optional affine(params) (for ``accelcal export``) and check(params, n_in, n_out).
Numpy only.
"""
from __future__ import annotations

import numpy as np

#: Huber's tuning constant (95 % efficiency at the normal, Huber 1964)
K = 1.345
#: IRLS iterations (it converges in a handful on calibration data; fixed, so the result is deterministic)
ITERATIONS = 20


def huber_affine(X: np.ndarray, t: np.ndarray) -> np.ndarray:
    """[c_1..c_n, d] minimizing Huber's loss of t - (X c + d), by IRLS from the least-squares start."""
    A = np.concatenate([X, np.ones((len(X), 1))], axis=1)
    coef, *_ = np.linalg.lstsq(A, t, rcond=None)
    for _ in range(ITERATIONS):
        r = t - A @ coef
        s = np.median(np.abs(r - np.median(r))) / 0.6745
        if not s > 0:
            break
        w = np.minimum(1.0, K / np.maximum(np.abs(r) / s, 1e-300))
        sw = np.sqrt(w)
        coef, *_ = np.linalg.lstsq(A * sw[:, None], t * sw, rcond=None)
    return coef


class HuberAffine:
    name = "huber"
    title = "robust affine (Huber IRLS, example plugin)"
    inputs = "raw"          # a_raw_x, a_raw_y, a_raw_z at the current sample
    options = None

    def fit(self, data) -> np.ndarray:
        # fitted on the within-power-up rows, as the built-in closed forms are: accelcal fits the
        # per-drive offsets itself afterwards
        X, T = data.within(data.X), data.within(data.targets)
        return np.concatenate([huber_affine(X, T[:, j]) for j in range(T.shape[1])])

    def affine(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(C (n_out, 3), d (n_out,)): a_cal = C a_raw + d."""
        coef = np.asarray(params, dtype=np.float64).reshape(-1, 4)
        return coef[:, :3], coef[:, 3]

    def predict(self, params: np.ndarray, X: np.ndarray) -> np.ndarray:
        C, d = self.affine(params)
        return X @ C.T + d

    def check(self, params: np.ndarray, n_in: int, n_out: int) -> None:
        if n_in != 3 or params.shape != (4 * n_out,):
            raise ValueError(f"expected {4 * n_out} parameters on 3 inputs, got {params.shape} on {n_in}")


TRAINER = HuberAffine()
