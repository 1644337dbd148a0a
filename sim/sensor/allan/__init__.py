"""Allan-deviation analysis of a static accelerometer or gyroscope record (IEEE Std 952-1997, Annex C).

One module per job: :mod:`.estimator` (overlapping ADEV and its confidence), :mod:`.theory` (the
configured unit's own curve, term by term), :mod:`.nbk` (the N/B/K fit and its intervals),
:mod:`.static` (a simulated unit at rest) and :mod:`.analysis` (the whole analysis of a record,
load and plot). Their public names are gathered here, so ``allan.analyze`` and
``allan.overlapping_adev`` read as before.
"""
from __future__ import annotations

from accelcal.sim.sensor.allan.analysis import (  # noqa: F401
    GYRO_UNITS,
    MIN_SECONDS,
    UG,
    UNITS,
    AxisAnalysis,
    analyze,
    load_recording,
    plot,
)
from accelcal.sim.sensor.allan.estimator import (  # noqa: F401
    CI_METHOD,
    CONFIDENCE,
    EDF_SLOPES,
    MIN_CLUSTERS,
    AllanCurve,
    confidence_interval,
    default_m,
    edf_mix,
    edf_table,
    overlapping_adev,
)
from accelcal.sim.sensor.allan.nbk import NBK_CI_METHOD, NBKFit, fit_nbk, nbk_intervals, slope_readoff  # noqa: F401
from accelcal.sim.sensor.allan.static import (  # noqa: F401
    GYRO_FINE_LSB,
    GYRO_K_REL_SD,
    GYRO_K_SHARE,
    GYRO_MAX_HOURS,
    SCENARIO,
    gyro_noise_unit,
    gyro_record,
    save_static_drive,
    static_gyro,
    static_gyro_series,
    static_seeds,
    static_series,
)
from accelcal.sim.sensor.allan.theory import (  # noqa: F401
    EXACT_ROUNDING_MAX_LSB,
    TERMS,
    chain_autocorr,
    code_positions,
    nominal_terms,
    rounding_check,
    theoretical_avar,
)
