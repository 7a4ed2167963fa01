"""Research apart from the product: studies and one-off analyses, run from the repository root
(``python -m studies.<name> ...``). Not installed (setup.py packages only ``gp3_ros``); they
import the product, never the reverse.

- ``predictor``: point-estimate, precision, scene and blend-grid studies of the trajectory
  predictor (the blend that ships is fitted by ``gp3 fit-blend``,
  :mod:`gp3_ros.prediction.graph.blend_fit`).
- ``blend_paired_se``: paired standard errors of a nested blend against constant velocity.
- ``policy_flatness``: how often a policy's acceleration density is undecided.
"""
