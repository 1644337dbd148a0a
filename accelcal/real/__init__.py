"""Real drives: a recorded car's streams brought onto the accelerometer's rows (each stream on its own
clock, aligned without inventing values across gaps), the fused pose's specific force as a reference
(never a truth), the simulator's twin of a real drive, and the band-by-band comparison of two drives.

Layer 2 (``accelcal.core.layers``): it reads the simulator (the twin, the encoder's differentiator) and
the calibrator's vocabulary; the viewer is handed what this computes, never the other way round."""
