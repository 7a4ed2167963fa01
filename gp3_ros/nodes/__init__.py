"""The rclpy nodes of the stack: thin adapters over the core (the only place rclpy is imported).

One node per module, each its own executable in ``lib/gp3_ros`` (``ros2 run gp3_ros <name>``):
``sim_bridge_node`` (:mod:`.sim_bridge`), ``trajectory_prediction_node``
(:mod:`.trajectory_prediction`), ``future_mask_node`` (:mod:`.future_mask`), ``planner_node``
(:mod:`.planner`), ``recorder_node`` (:mod:`.recorder`). The topic contract is
:mod:`.contract` (documented in ``msg_docs/``), the message conversions :mod:`.messages` (pure
functions), the parameters :mod:`.settings` (``config/nodes.yaml``) and the process launcher
that ``gp3 stack`` uses :mod:`.launcher`. Importing this package imports no rclpy.
"""
