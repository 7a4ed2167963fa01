"""What every gp3_ros node shares: parameters from config/nodes.yaml, QoS from the contract,
rejected-input reporting on /diagnostics, and ``main`` (``--help`` without a ROS graph, a
one-line error and exit code 2 for a bad parameter, clean shutdown on Ctrl-C / SIGTERM)."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import sys
import time
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from gp3_ros.core.config import flatten, from_dict, unflatten
from gp3_ros.core.errors import ConfigError, Gp3Error
from gp3_ros.nodes import messages
from gp3_ros.nodes.contract import DIAGNOSTICS, Topic
from gp3_ros.nodes.settings import node_defaults


def qos(t: Topic, depth: int | None = None) -> QoSProfile:
    """The contract QoS of ``t`` (``depth`` overrides the history depth)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth or t.depth,
        reliability=(ReliabilityPolicy.RELIABLE if t.reliability == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if t.durability == "transient_local"
                    else DurabilityPolicy.VOLATILE))


def message_class(type_name: str):
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


_PTYPE = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def _ptype(value: Any) -> int:
    if isinstance(value, list):
        return ParameterType.PARAMETER_STRING_ARRAY
    return _PTYPE[type(value)]


def declare_config(node: Node, defaults: Any) -> Any:
    """Declare one parameter per field of ``defaults`` (description, type, default); return the
    validated dataclass of the values the node got (raises ConfigError naming the parameter)."""
    flat = flatten(defaults)
    values = {}
    for key, (value, doc) in flat.items():
        desc = ParameterDescriptor(description=doc, type=_ptype(value))
        try:
            node.declare_parameter(key, value, desc)
            got = node.get_parameter(key).value
        except Exception as e:  # rclpy's InvalidParameterTypeException and friends
            raise ConfigError(f"{node.get_name()}: parameter {key}: {str(e).splitlines()[0]}"
                              ) from None
        if isinstance(value, float) and isinstance(got, int):
            got = float(got)
        values[key] = list(got) if isinstance(value, list) else got
    return from_dict(type(defaults), unflatten(values), node.get_name())


class Gp3Node(Node):
    """A Node with the gp3 parameters, diagnostics and a ``finished`` future for ``main``."""

    def __init__(self, name: str):
        super().__init__(name)
        self.params = declare_config(self, node_defaults(name))
        self.finished = Future()
        self.exit_code = 0
        self._diag = self.create_publisher(message_class(DIAGNOSTICS.type_name),
                                           DIAGNOSTICS.name, qos(DIAGNOSTICS))
        self._last_reject: dict[str, float] = {}
        self.rejected = 0

    def publisher(self, t: Topic):
        return self.create_publisher(message_class(t.type_name), t.name, qos(t))

    def subscribe(self, t: Topic, callback: Callable, raw: bool = False):
        return self.create_subscription(message_class(t.type_name), t.name, callback, qos(t),
                                        raw=raw)

    def diagnose(self, level: str, message: str, ns: int = 0, **values) -> None:
        self._diag.publish(messages.diagnostic_msg(self.get_name(), level, message, ns, values))

    def reject(self, what: str, error: Exception, ns: int = 0) -> None:
        """A malformed input: log why (at most once a second per kind) and tell /diagnostics."""
        self.rejected += 1
        now = time.monotonic()
        if now - self._last_reject.get(what, -1e9) >= 1.0:
            self._last_reject[what] = now
            self.get_logger().warning(f"rejected {what}: {error}")
        self.diagnose("warn", f"rejected {what}: {error}", ns, rejected=self.rejected)

    def finish(self, code: int = 0) -> None:
        self.exit_code = code
        if not self.finished.done():
            self.finished.set_result(code)

    def close(self) -> None:
        """Release what the node holds (files, the world) before it is destroyed."""


def parameter_help(name: str) -> str:
    rows = [f"  {k} (default {v!r}): {doc}" for k, (v, doc) in
            flatten(node_defaults(name)).items()]
    return ("ROS parameters (config/nodes.yaml; set with --ros-args -p name:=value or "
            "--params-file FILE):\n" + "\n".join(rows))


def node_main(factory: Callable[[], Gp3Node], name: str, description: str
              ) -> Callable[[list[str] | None], int]:
    """``main(argv)`` of one node executable."""

    def main(argv: list[str] | None = None) -> int:
        argv = list(sys.argv if argv is None else argv)
        ours = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
        parser = argparse.ArgumentParser(prog=name, description=description,
                                         epilog=parameter_help(name),
                                         formatter_class=argparse.RawDescriptionHelpFormatter)
        parser.parse_args(ours)  # --help answers here, before any ROS graph exists
        try:
            rclpy.init(args=argv)
        except Exception as e:  # malformed --ros-args: rcl says why, deep inside its message
            reason = str(e).split("Error:")[-1].split(", at ")[0].strip() or str(e)
            print(f"{name}: error: --ros-args: {reason}", file=sys.stderr)
            return 2
        node = None
        executor = SingleThreadedExecutor()
        try:
            node = factory()
            executor.add_node(node)
            executor.spin_until_future_complete(node.finished)
        except Gp3Error as e:
            print(f"{name}: error: {e}", file=sys.stderr)
            return e.exit_code if hasattr(e, "exit_code") else 2
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            if node is not None:
                try:
                    node.close()
                finally:
                    executor.shutdown()
                    node.destroy_node()
            rclpy.try_shutdown()
        return node.exit_code if node is not None else 0

    return main


def dataclass_values(obj: Any) -> dict:
    return dataclasses.asdict(obj)
