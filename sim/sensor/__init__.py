"""The sensors of a drive: the MEMS accelerometer (with its gyroscope and temperature sensor) as
a spec (:mod:`.spec`, read from files by :mod:`.spec_file`; presets in ``presets/``; units and
standard gravity from the one table of :mod:`accelcal.core.units`), a unit drawn from it
(:mod:`.unit`, one entry per term in ``unit.TERMS``, each on its named random stream of
:mod:`accelcal.sim.seeds`), the forward chain (:mod:`.chain`), its deterministic per-axis terms
beside their inverse (:mod:`.transfer`), the output register (:mod:`.register`), the noise
generators and their closed forms (:mod:`.noise`), the die temperature and its reading
(:mod:`.thermal`), the wheel encoder (:mod:`.encoder`) and Allan-deviation analysis
(:mod:`.allan`). It corrupts whatever truth it is handed: it imports nothing of the path or the
vehicle room."""
