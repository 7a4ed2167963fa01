"""gp3_ros: the GP3Net planner (graph prediction + future occupancy masks + PPO) on SUMO and ROS 2.

The pure-Python core lives in the subpackages (no rclpy import anywhere outside ``gp3_ros.nodes``):

- ``gp3_ros.core``        shared state types, config loading and validation, errors, paths
- ``gp3_ros.world``       SUMO towns, demand, the libsumo session, ego dynamics, the driving world
- ``gp3_ros.rules``       mission route geometry, infractions, assigned speed and the reward
- ``gp3_ros.metrics``     CARLA Leaderboard / NoCrash driving metrics
- ``gp3_ros.env``         gymnasium environment and its multi-process vectorised version
- ``gp3_ros.agents``      drivers (the SUMO autopilot)
- ``gp3_ros.observation`` BEV context / past / future masks and measurements (O = [O_c; O_p; O_f; O_m])
- ``gp3_ros.prediction``  the prediction interface, baselines, and the graph-based predictor
- ``gp3_ros.cli``         the ``gp3`` command line
- ``gp3_ros.nodes``       thin rclpy adapters
"""

__version__ = "0.2.1"
