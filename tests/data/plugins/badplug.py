"""Broken plugin trainers for tests/test_plugins.py: each fails one way (numpy only)."""
import numpy as np


class Good:
    name, title, inputs, options = "good", "a working affine plugin (least squares)", "raw", None

    def fit(self, data):
        A = np.concatenate([data.within(data.X), np.ones((len(data.X), 1))], axis=1)
        coef, *_ = np.linalg.lstsq(A, data.within(data.targets), rcond=None)
        return coef.T.ravel()

    def predict(self, params, X):
        coef = params.reshape(-1, 4)
        return X @ coef[:, :3].T + coef[:, 3]


class Raises(Good):
    name = "raises"

    def fit(self, data):
        raise ZeroDivisionError("the plugin divided by zero")


class ReturnsNaN(Good):
    name = "returns-nan"

    def fit(self, data):
        return np.full(4 * len(data.axes), np.nan)


class WrongShape(Good):
    name = "wrong-shape"

    def predict(self, params, X):
        return np.zeros((len(X), 7))


class PredictNaN(Good):
    name = "predict-nan"

    def predict(self, params, X):
        return np.full((len(X), params.size // 4), np.nan)


class NoAffine(Good):
    """Works, but has no linear form: `accelcal export` must refuse it."""
    name = "no-affine"


class NoPredict:
    name, title = "no-predict", "lacks predict"

    def fit(self, data):
        return np.zeros(4)


GOOD, RAISES, NAN, SHAPE, PREDICT_NAN, NO_AFFINE, NO_PREDICT = (
    Good(), Raises(), ReturnsNaN(), WrongShape(), PredictNaN(), NoAffine(), NoPredict())
