"""Trajectory prediction: the interface, track history, baselines, the graph-based model, the
per-class routing (:mod:`.routing`, used by the observation builder and the ROS prediction node
alike) and the prediction cadence with interpolation in time (:mod:`.cadence`)."""
