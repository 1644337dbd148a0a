"""Reference paths: a scenario file (:mod:`.scenario_spec`) becomes a C2 path (:mod:`.reference`)
through highway-env traffic (:mod:`.highway_adapter`, :mod:`.traffic`, the ego's driver
:mod:`.ego`, smoothing :mod:`.smoothing`) or a canonical manoeuvre (:mod:`.manoeuvres`), on a
road (:mod:`.road`: grade, banking, ISO 8608 roughness); :mod:`.scenario` finds, builds and
caches them. Imports nothing of the vehicle or the sensor."""
