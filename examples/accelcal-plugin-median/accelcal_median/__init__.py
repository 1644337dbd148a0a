"""An example accelcal plugin: the ``huber`` trainer (:mod:`accelcal_median.trainer`)."""
