"""The GP3Net observation O = [O_c; O_p; O_f; O_m] (one pure-Python module for env and ROS nodes).

- ``static_map``: the town's static layers, rasterised once into a bit-packed tiled raster.
- ``bev``: the ego-centred crop geometry and the batched cv2 drawing of dynamic layers.
- ``future_masks``: predicted trajectories -> Gaussian future occupancy masks.
- ``builder``: ``ObservationBuilder`` (reset / update(state) / build) and its config.
- ``render``: PNG figures of an observation (tiles + colour composite).
"""

from gp3_ros.observation.builder import (MEASUREMENT_NAMES, Observation, ObservationBuilder,
                                         ObservationConfig, load_observation_config,
                                         make_observation_builder)
from gp3_ros.observation.future_masks import FutureConfig, FutureMaskGenerator
from gp3_ros.observation.static_map import StaticMap, StaticMapConfig

__all__ = ["MEASUREMENT_NAMES", "Observation", "ObservationBuilder", "ObservationConfig",
           "load_observation_config", "make_observation_builder", "FutureConfig",
           "FutureMaskGenerator", "StaticMap", "StaticMapConfig"]
