"""The vehicle and its truth: the MuJoCo car (:mod:`.car`), its tyres (:mod:`.tyre`), the
tracking controller (:mod:`.control`) and the truth of a drive (:mod:`.truth`: kinematic replay
or dynamic tracking of a reference path). Reads paths and roads from :mod:`accelcal.sim.path`;
knows nothing of the sensor."""
