"""The sensors of a drive: the MEMS accelerometer (with its gyroscope and temperature sensor) as
a spec (:mod:`.spec`, read from files by :mod:`.spec_file`; presets in ``presets/``), a unit
drawn from it (:mod:`.unit`), the forward chain and its inverse (:mod:`.chain`), the noise
generators and their closed forms (:mod:`.noise`), the die temperature and its reading
(:mod:`.thermal`), the wheel encoder (:mod:`.encoder`) and Allan-deviation analysis
(:mod:`.allan`). It corrupts whatever truth it is handed: it imports nothing of the path or the
vehicle room."""
