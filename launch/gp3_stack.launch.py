"""The whole gp3_ros stack for a ROS 2 Jazzy install: ``ros2 launch gp3_ros gp3_stack.launch.py``.

Arguments: ``town`` (town01), ``routes`` (5), ``policy`` (gp3, or a checkpoint path), ``seed``
(0), ``density`` (regular), ``mode`` (lockstep | realtime), ``record`` (an .mcap path; empty: no
recorder), ``run_dir`` (where the run's parameter file goes), ``lag_steps`` (the run's
``prediction.lag_steps``; empty: the policy's). The parameter file is made by the
same code as ``gp3 stack`` (gp3_ros.nodes.launcher.prepare_run: config/nodes.yaml plus the run's
values, the policy's observation config and O_f mode), and the Fast DDS profile with a large
shared-memory segment and the malloc settings of ``gp3 stack`` (``MALLOC_ENV``) are set for every
node. Each node gets ``respawn``, ``respawn_delay`` and its
niceness (``nice``, as a ``nice -n`` prefix) from its section of the run's parameter file, as
``gp3 stack`` supervises them (gp3_ros.nodes.supervisor). The launch ends when the bridge has
driven its routes.
"""

import os
import tempfile

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler,
                            SetEnvironmentVariable)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {"town": "town01", "routes": "5", "policy": "gp3", "seed": "0", "density": "regular",
             "mode": "lockstep", "record": "", "run_dir": "", "lag_steps": ""}


def _nodes(context):
    from gp3_ros.core.paths import config_dir
    from gp3_ros.nodes.launcher import MALLOC_ENV, prepare_run
    from gp3_ros.nodes.settings import load_nodes_config

    arg = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    run_dir = arg["run_dir"] or tempfile.mkdtemp(prefix="gp3_stack_")
    params, names = prepare_run(run_dir, policy=arg["policy"], town=arg["town"],
                                density=arg["density"], seed=int(arg["seed"]),
                                routes=int(arg["routes"]), mode=arg["mode"],
                                record=arg["record"] or None,
                                lag_steps=int(arg["lag_steps"]) if arg["lag_steps"] else None)
    actions = [SetEnvironmentVariable("FASTRTPS_DEFAULT_PROFILES_FILE",
                                      os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE",
                                                     str(config_dir() / "fastdds_shm.xml")))]
    actions += [SetEnvironmentVariable(k, os.environ.get(k, v)) for k, v in MALLOC_ENV.items()]
    cfg = load_nodes_config(params)

    def node(name):
        p = getattr(cfg, name).ros__parameters
        nice = int(getattr(p, "nice", 0))
        return Node(package="gp3_ros", executable=name, name=name, parameters=[str(params)],
                    output="screen", respawn=bool(getattr(p, "respawn", False)),
                    respawn_delay=float(getattr(p, "respawn_delay", 0.0)),
                    prefix=f"nice -n {nice}" if nice else None)

    nodes = {n: node(n) for n in names}
    actions += list(nodes.values())
    actions.append(RegisterEventHandler(OnProcessExit(
        target_action=nodes["sim_bridge_node"],
        on_exit=[EmitEvent(event=Shutdown(reason="the bridge drove its routes"))])))
    return actions


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(k, default_value=v) for k, v in ARGUMENTS.items()]
        + [OpaqueFunction(function=_nodes)])
