"""Trajectory prediction: the interface, track history, baselines and the graph-based model."""
