"""Why a trainer stopped: every ``stop_reason`` a trainer can give, in one table.

A model's ``stop_reason`` (the rows' ``stop_reason``, the model file's) is one of :data:`STOP_REASONS`;
the fit stage (:mod:`accelcal.calib.stages.fit`) refuses any other, so a new reason is added here,
with its meaning, before a trainer may give it. The iterative tests are MATLAB ``trainlm``'s, in its
order (:func:`accelcal.calib.lsq.stop_test`, then :func:`accelcal.calib.lsq.epoch_stop` after an
accepted step).
"""
from __future__ import annotations

#: stop reason -> what it means (the trainers that give it)
STOP_REASONS: dict[str, str] = {
    "goal": "the training MSE reached the performance goal (lm, gn: options.goal; gd: goal; adam: target_loss)",
    "epochs": "the epoch cap was reached (options.epochs)",
    "min_grad": "the gradient norm fell below options.min_grad",
    "max_fail": "the validation loss failed to improve max_fail epochs in a row (early stopping; best weights kept)",
    "ftol": "the relative decrease of the objective in an accepted step fell below options.ftol",
    "mu_max": "no damped step lowered the objective before mu exceeded mu_max (lm)",
    "line_search": "no step along the Gauss-Newton direction lowered the loss within max_halvings halvings (gn)",
    "diverged": "the weights became non-finite (gd, adam; the best finite weights kept)",
    "closed_form": "solved in closed form by least squares, no iterations (linear, fir)",
    "identity": "nothing fitted: the raw output (none)",
    "plugin": "a plugin trainer's fit returned (accelcal.calib.plugin; how it stopped is the plugin's own)",
}


def meaning(reason: str | None) -> str:
    """What ``reason`` means; KeyError naming the known reasons for any other."""
    try:
        return STOP_REASONS[reason]
    except KeyError:
        raise KeyError(f"stop reason {reason!r} is not in accelcal.calib.stop_reasons.STOP_REASONS "
                       f"({', '.join(STOP_REASONS)})") from None
