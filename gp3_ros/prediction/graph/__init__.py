"""The graph-based (Trajectron-style) trajectory predictor of GP3Net.

The configuration dataclasses live in :mod:`.config` (importable without torch, so that the CLI
and the observation code can read ``config/predictor.yaml`` cheaply) and are re-exported here; the
network lives in :mod:`.model`, the dynamic scene graph in :mod:`.scene_graph`, the
:class:`~.predictor.GraphPredictor` (the interface implementation) in :mod:`.predictor`, the
inference path in :mod:`.fast` and :mod:`.native`, the blend with constant velocity in
:mod:`.cv_blend` and its fit (``gp3 fit-blend``) in :mod:`.blend_fit`.
"""

from gp3_ros.prediction.graph.config import (CLASS_BY_NAME, ClassConfig, EvalConfig,
                                             InferenceConfig, ModelConfig, PedestrianClassConfig,
                                             PedestrianModelConfig, PredictorConfig, TrainConfig,
                                             load_predictor_config)

__all__ = ["CLASS_BY_NAME", "ClassConfig", "EvalConfig", "InferenceConfig", "ModelConfig",
           "PedestrianClassConfig", "PedestrianModelConfig", "PredictorConfig",
           "TrainConfig", "load_predictor_config"]
