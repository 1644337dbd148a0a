"""Simulation, in three rooms and a top floor (README, "How a drive is made"):

* :mod:`accelcal.sim.path` -- reference paths: scenarios and their files, highway-env traffic and
  the ego's driver, canonical manoeuvres, smoothing splines, the road (grade, banking, roughness);
* :mod:`accelcal.sim.vehicle` -- the MuJoCo car, its tyres, its tracking controller and the truth
  it gives (specific force, angular rate, pose);
* :mod:`accelcal.sim.sensor` -- the MEMS accelerometer, gyroscope and temperature sensor (spec,
  per-unit draw, forward chain and its inverse, noise generators, presets), the wheel encoder,
  and Allan-deviation analysis;
* on top: :mod:`accelcal.sim.pipeline` (scenario -> drive file), :mod:`accelcal.sim.trajectory`
  (a user's own path -> drive) and :mod:`accelcal.sim.seeds` (the seed tree every room draws from).

The vehicle room reads paths and roads; the sensor room reads neither (it corrupts whatever truth
it is given); ``tests/test_layers.py`` enforces it.
"""
