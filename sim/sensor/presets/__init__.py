"""Accelerometer presets, one TOML file each, shipped as package data (``accelcal.sim.sensor.presets``)."""
