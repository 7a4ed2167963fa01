"""What every gp3_ros node shares: parameters from config/nodes.yaml, QoS from the contract,
its status on /diagnostics (a :class:`~gp3_ros.nodes.status.StatusReporter`: 1 Hz and on
transitions), rejected-input reporting, the ego state + objects feed of a step, and ``main``
(``--help`` without a ROS graph, a one-line error and exit code 2 for a bad parameter, clean
shutdown on Ctrl-C / SIGTERM)."""

from __future__ import annotations

import argparse
import atexit
import dataclasses
import gc
import importlib
import json
import os
import sys
import time
from typing import Any, Callable

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from gp3_ros.core.config import flatten, from_dict, unflatten
from gp3_ros.core.errors import ConfigError, Gp3Error, InputError
from gp3_ros.core.files import write_atomic
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages
from gp3_ros.nodes.contract import DIAGNOSTICS, Topic
from gp3_ros.nodes.settings import node_defaults, parse_await
from gp3_ros.nodes.status import StatusReporter
from gp3_ros.nodes.sync import StepFeed, StepInputs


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
            if value == []:  # an empty list has no type of its own (nor has `[]` in a file)
                node.declare_parameter(key, Parameter.Type.STRING_ARRAY, desc)
                got = node.get_parameter(key).value if node.has_parameter(key) else []
            else:
                node.declare_parameter(key, value, desc)
                got = node.get_parameter(key).value
        except ParameterUninitializedException:
            got = []
        except Exception as e:  # rclpy's InvalidParameterTypeException and friends
            raise ConfigError(f"{node.get_name()}: parameter {key}: {str(e).splitlines()[0]}"
                              ) from None
        if isinstance(value, float) and isinstance(got, int):
            got = float(got)
        values[key] = list(got) if isinstance(value, list) else got
    return from_dict(type(defaults), unflatten(values), node.get_name())


class CallbackTimes:
    """Where a message's time goes in a node, per subscription callback (``gp3 bench stack
    --callback-times``; off unless ``GP3_CALLBACK_TIMES`` names a folder): ``wait`` from the
    publisher's send (the message's DDS source timestamp) to the callback's start (delivery and
    waiting for the executor, i.e. for a core), ``run`` the callback's wall time, ``cpu`` its
    thread CPU time (``run - cpu``: preempted), ``gc`` the garbage collector's pauses inside it.
    One JSON file per process, ``callbacks-<pid>.json``, written at exit."""

    def __init__(self, folder: str):
        self.folder = folder
        self.rows: dict[str, list[tuple[int, float, float, float, float]]] = {}
        self._gc_ns = 0  # GC pause time so far in this process
        self._gc_start = 0

        def on_gc(phase: str, info: dict) -> None:
            if phase == "start":
                self._gc_start = time.perf_counter_ns()
            else:
                self._gc_ns += time.perf_counter_ns() - self._gc_start

        self._on_gc = on_gc
        gc.callbacks.append(on_gc)
        atexit.register(self.close)

    def wrap(self, node: str, topic: str, callback: Callable, with_info: bool = False
             ) -> Callable:
        """``callback(msg)`` (``callback(msg, info)`` with ``with_info``), timed."""
        rows = self.rows.setdefault(f"{node} {topic}", [])

        def timed(msg, info) -> None:
            wall0, cpu0, gc0 = time.time_ns(), time.thread_time_ns(), self._gc_ns
            try:
                callback(msg, info) if with_info else callback(msg)
            finally:
                wall1, cpu1 = time.time_ns(), time.thread_time_ns()
                rows.append((int(info["source_timestamp"]),
                             (wall0 - info["source_timestamp"]) / 1e6, (wall1 - wall0) / 1e6,
                             (cpu1 - cpu0) / 1e6, (self._gc_ns - gc0) / 1e6))

        return timed

    def close(self) -> None:
        """Write the file and stop timing the collector."""
        self.write()
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)
        atexit.unregister(self.close)

    def write(self) -> None:
        cols = ("sent_ns", "wait_ms", "run_ms", "cpu_ms", "gc_ms")
        write_atomic(os.path.join(self.folder, f"callbacks-{os.getpid()}.json"), json.dumps(
            {key: dict(zip(cols, map(list, zip(*rows)))) for key, rows in self.rows.items()
             if rows}))


CALLBACK_TIMES: CallbackTimes | None = None
if os.environ.get("GP3_CALLBACK_TIMES"):
    CALLBACK_TIMES = CallbackTimes(os.environ["GP3_CALLBACK_TIMES"])


class Gp3Node(Node):
    """A Node with the gp3 parameters, its status, and a ``finished`` future for ``main``."""

    #: True: the status is ticked with the stamps of the inputs (sim time); False: the 1 Hz
    #: wall-clock timer ticks it (a node without stamped inputs, such as the recorder)
    stamped_status = False
    #: True: the node waits for its ``await_matched`` itself while it spins (the bridge's
    #: start-up gate); False: :func:`node_main` waits before it spins (:meth:`wait_matched`)
    gates_its_start = False

    def __init__(self, name: str):
        super().__init__(name)
        self.params = declare_config(self, node_defaults(name))
        # before any subscription: a node awaited by the bridge is scheduled as it will run
        # (a recorder still normally scheduled while the others run SCHED_FIFO flat out lost
        # the first seconds of the run); main applies it again to the threads made since
        apply_realtime(getattr(self.params, "realtime_priority", 0))
        self.finished = Future()
        self.exit_code = 0
        self._diag = self.create_publisher(message_class(DIAGNOSTICS.type_name),
                                           DIAGNOSTICS.name, qos(DIAGNOSTICS))
        self._last_reject: dict[str, float] = {}
        self.status = StatusReporter(self._emit_status, 1.0, self.status_values)
        if not self.stamped_status:
            self.create_timer(1.0, lambda: self.status.tick(time.time_ns()))

    @property
    def rejected(self) -> int:
        return self.status.rejected

    def unmatched(self, wanted: dict[str, int]) -> dict[str, str]:
        """``{topic: "k/n matched"}`` for each of this node's publishers that has matched fewer
        subscriptions than ``wanted`` asks (a topic it does not publish, such as a viz topic
        with ``publish_viz: false``, is not awaited). A match is the writer's: what DDS sends
        to and keeps for a reliable reader, unlike a subscription that is only in the graph."""
        have = {p.topic_name: p for p in self.publishers}
        out = {}
        for topic, n in wanted.items():
            if topic in have and have[topic].get_subscription_count() < n:
                out[topic] = f"{have[topic].get_subscription_count()}/{n} matched"
        return out

    def wait_matched(self) -> bool:
        """Block (before the node spins) until its publishers have the matches of its
        ``await_matched``, at most ``await_timeout_s``; what comes in meanwhile waits in the
        subscriptions' queues. False (and said in the log) at the time-out."""
        wanted = parse_await(self.params.await_matched, "await_matched")
        start = time.monotonic()
        while (missing := self.unmatched(wanted)) and \
                time.monotonic() - start < self.params.await_timeout_s:
            time.sleep(0.01)
        if missing:
            self.get_logger().error(f"running on without every match after "
                                    f"{self.params.await_timeout_s:g} s: {missing}")
            return False
        if wanted:
            self.get_logger().info(f"matched {len(wanted)} publishers in "
                                   f"{time.monotonic() - start:.2f} s")
        return True

    def publisher(self, t: Topic):
        return self.create_publisher(message_class(t.type_name), t.name, qos(t))

    def subscribe(self, t: Topic, callback: Callable, raw: bool = False):
        if CALLBACK_TIMES is not None:
            callback = CALLBACK_TIMES.wrap(self.get_name(), t.name, callback)
        return self.create_subscription(message_class(t.type_name), t.name, callback, qos(t),
                                        raw=raw)

    def subscribe_steps(self, on_step: Callable[[StepInputs], None] | None = None,
                        on_ego: Callable | None = None, feed: StepFeed | None = None
                        ) -> StepFeed | None:
        """Subscribe to the ego state (``on_ego(ns, ego, step, episode)``) and, with
        ``on_step``, to the objects too: ``on_step(StepInputs)`` once per complete step. Or
        put both into ``feed``, a step feed that nodes of one process share (the process's
        track histories, :mod:`gp3_ros.nodes.tracks`): a step completes there once."""
        if feed is None and on_step is not None:
            feed = StepFeed(on_step)

        def ego_msg(msg) -> None:
            try:
                ego, step, episode, ns = messages.ego_from_msg(msg)
            except InputError as e:
                self.reject("ego state", e)
                return
            self.status.tick(ns)
            if on_ego is not None:
                on_ego(ns, ego, step, episode)
            if feed is not None:
                feed.put("ego", ns, (ego, step, episode))

        def objects_msg(msg) -> None:
            try:
                vehicles, pedestrians, ns = messages.objects_from_msg(msg)
            except InputError as e:
                self.reject("objects", e)
                return
            feed.put("objects", ns, (vehicles, pedestrians))

        self.subscribe(C.EGO_STATE, ego_msg)
        if feed is not None:
            self.subscribe(C.OBJECTS, objects_msg)
        return feed

    def _emit_status(self, level: str, message: str, ns: int, values: dict) -> None:
        self._diag.publish(messages.diagnostic_msg(self.get_name(), level, message, ns, values))

    def status_values(self) -> dict:
        """The node's counters, in the key-values of every status."""
        return {}

    def reject(self, what: str, error: Exception, ns: int = 0) -> None:
        """A malformed input: log why (at most once a second per kind) and count it in the
        status (a status at once for the first of its kind in a period)."""
        now = time.monotonic()
        if now - self._last_reject.get(what, -1e9) >= 1.0:
            self._last_reject[what] = now
            self.get_logger().warning(f"rejected {what}: {error}")
        self.status.rejected_input(what, str(error))

    def finish(self, code: int = 0) -> None:
        self.exit_code = code
        if not self.finished.done():
            self.finished.set_result(code)

    def close(self) -> None:
        """Release what the node holds (files, the world) before it is destroyed."""


def apply_realtime(priority: int, pid: int = 0) -> str:
    """Every thread of process ``pid`` (0: this one; the DDS threads included) to SCHED_FIFO at
    ``priority`` (0: leave the scheduler as it is), with SCHED_RESET_ON_FORK so that a child
    process starts normal again. Returns what the threads run under now, for the log: ``"fifo
    <priority>"``, ``"other"``, or ``"other (<why>)"`` where the system refused (no
    CAP_SYS_NICE / rtprio limit): the node runs on, normally scheduled.

    Why: on the 2 shared cores the command's latency was mostly the wait for a core behind
    other work (the PPO trainer's nice 19 does not hold across sessions: each session is its
    own CFS group, kernel autogroup). Measured (gp3 bench stack, docs/ros.md "Speed"): p99 84-88
    -> 20-24 ms at load 7-8. RT throttling (kernel.sched_rt_runtime_us, 95 % by default) still
    leaves the other work its share."""
    if priority <= 0:
        return "other"
    folder = f"/proc/{pid or os.getpid()}/task"
    try:
        for tid in sorted(int(t) for t in os.listdir(folder)):
            os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                                  os.sched_param(priority))
    except PermissionError as e:
        return f"other ({e.strerror or e}: SCHED_FIFO needs CAP_SYS_NICE or an rtprio limit)"
    except (OSError, AttributeError) as e:
        return f"other ({e})"
    return f"fifo {priority}"


def realtime(priority: int, logger) -> None:
    """:func:`apply_realtime` for a node's process, said in its log."""
    got = apply_realtime(priority)
    if priority > 0 and not got.startswith("fifo"):
        logger.warning(f"realtime_priority {priority} not applied: {got}")
    elif priority > 0:
        logger.info(f"scheduling: SCHED_FIFO priority {priority}")


def freeze_heap() -> None:
    """After the nodes are made: collect once, then move every object alive (modules, torch,
    the world, the maps) to the collector's permanent generation, so that the collections
    during the run scan only what the steps allocate. Measured (gp3 bench stack
    --callback-times, docs/ros.md): without it a full collection in the planner paused a
    callback for up to 0.5 s."""
    gc.collect()
    gc.freeze()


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
            freeze_heap()
            realtime(node.params.realtime_priority, node.get_logger())
            if not node.gates_its_start:
                node.wait_matched()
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
