"""gp3_container: every node of a run in one process and one executor, like a component container.

``python -m gp3_ros.nodes.container --nodes trajectory_prediction_node,...,sim_bridge_node
--ros-args --params-file <run>/nodes.yaml`` makes each node (the same classes as the node
executables, each with its own parameter section of the file), spins them in one
SingleThreadedExecutor until the bridge has driven its routes, and exits with the bridge's exit
code (2 with one line for a bad parameter). ``gp3 stack --compose`` starts it.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time

from gp3_ros.core.errors import Gp3Error

#: seconds the container keeps spinning after the bridge finished (its last messages delivered)
LINGER_S = 0.5

NODE_CLASSES = {"sim_bridge_node": ("gp3_ros.nodes.sim_bridge", "SimBridgeNode"),
                "trajectory_prediction_node": ("gp3_ros.nodes.trajectory_prediction",
                                               "TrajectoryPredictionNode"),
                "future_mask_node": ("gp3_ros.nodes.future_mask", "FutureMaskNode"),
                "planner_node": ("gp3_ros.nodes.planner", "PlannerNode"),
                "recorder_node": ("gp3_ros.nodes.recorder", "RecorderNode")}


def make_nodes(names: list[str], executor=None, nodes: dict | None = None) -> dict:
    """The nodes ``names`` (rclpy initialised), in that order, into ``nodes`` (so that those
    made before an error can be closed) and ``executor`` if given: one process, so one set of
    track histories for all (:mod:`gp3_ros.nodes.tracks`)."""
    nodes = {} if nodes is None else nodes
    for n in names:  # the bridge last: it starts the world once the others are subscribed
        module, cls = NODE_CLASSES[n]
        nodes[n] = getattr(importlib.import_module(module), cls)()
        if executor is not None:
            executor.add_node(nodes[n])
    return nodes


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    ours = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    parser = argparse.ArgumentParser(prog="gp3_container", description=__doc__.split("\n")[0])
    parser.add_argument("--nodes", required=True,
                        help="comma-separated node names (" + ", ".join(NODE_CLASSES) + ")")
    args = parser.parse_args(ours)
    names = [n for n in args.nodes.split(",") if n]
    unknown = [n for n in names if n not in NODE_CLASSES]
    if unknown or "sim_bridge_node" not in names:
        print(f"gp3_container: error: --nodes {args.nodes}: needs sim_bridge_node and only "
              f"known nodes (unknown: {unknown})", file=sys.stderr)
        return 2

    # rclpy, networkx, gymnasium: loaded on first use, not when this module is imported
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from gp3_ros.nodes.common import freeze_heap, realtime

    rclpy.init(args=argv)
    executor = SingleThreadedExecutor()
    nodes = {}
    code = 0
    try:
        make_nodes(names, executor, nodes)
        freeze_heap()
        bridge = nodes["sim_bridge_node"]
        # one thread serves every node: the highest priority any of them asks for
        realtime(max(n.params.realtime_priority for n in nodes.values()), bridge.get_logger())
        for n in nodes.values():
            if not n.gates_its_start:
                n.wait_matched()
        executor.spin_until_future_complete(bridge.finished)
        code = bridge.exit_code
        # what the bridge's last step sent still reaches the recorder and the others
        end = time.monotonic() + LINGER_S
        while rclpy.ok() and time.monotonic() < end:  # a Ctrl-C meanwhile shut the context
            executor.spin_once(timeout_sec=0.05)
    except Gp3Error as e:
        print(f"gp3_container: error: {e}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in reversed(list(nodes.values())):
            try:
                node.close()
            except Exception as e:  # one node failing to close must not keep the others open
                print(f"gp3_container: {node.get_name()}: close failed: {e}", file=sys.stderr)
        executor.shutdown()
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
