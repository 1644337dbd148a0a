"""The options of the Levenberg-Marquardt trainer (:mod:`accelcal.calib.lm`), apart from it.

The defaults are MATLAB ``trainlm``'s ``net.trainParam`` (Hagan & Menhaj 1994: mu=1e-3,
mu_dec=0.1, mu_inc=10, mu_max=1e10, epochs=1000, min_grad=1e-7, max_fail=6, goal=0);
:mod:`accelcal.calib.lm`'s docstring describes what each one does. They live in this module,
which imports no torch, so that `accelcal calibrate --help` can print them when its parser is
built: importing :mod:`accelcal.calib.lm` costs torch's import (1.7 s CPU), for every command,
``accelcal --help`` included (cli.py builds every command's parser).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class LMOptions:
    mu: float = 1e-3
    mu_dec: float = 0.1
    mu_inc: float = 10.0
    mu_max: float = 1e10
    epochs: int = 1000
    min_grad: float = 1e-7
    max_fail: int = 6
    goal: float = 0.0
    damping: str = "identity"      # "identity" (trainlm) | "marquardt"
    update: str = "trainlm"        # "trainlm" | "nielsen"
    ftol: float = 0.0
    regularization: str = "none"   # "none" | "bayes" (trainbr)

    def __post_init__(self):
        if self.regularization not in ("none", "bayes"):
            raise ValueError(f"regularization must be 'none' or 'bayes', got {self.regularization!r}")
        if self.damping not in ("identity", "marquardt"):
            raise ValueError(f"damping must be 'identity' or 'marquardt', got {self.damping!r}")
        if self.update not in ("trainlm", "nielsen"):
            raise ValueError(f"update must be 'trainlm' or 'nielsen', got {self.update!r}")
        if not (self.mu > 0 and self.mu_inc > 1 and 0 < self.mu_dec < 1 and self.mu_max > 0):
            raise ValueError("mu > 0, mu_inc > 1, 0 < mu_dec < 1 and mu_max > 0 are required")
        if self.epochs < 0 or self.max_fail < 0:
            raise ValueError("epochs and max_fail must be >= 0")

    def to_dict(self) -> dict:
        return asdict(self)
