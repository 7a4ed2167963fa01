"""recorder_node: records topics of the contract to a rosbag2-compatible MCAP file or bag.

Subscribes to each chosen topic (``topics`` / ``exclude`` regular expressions) with its contract
QoS and takes the messages serialised (no decoding), logging them with the receive time and the
sender's source time into zstd-compressed chunks (``compression``). The file stays a complete MCAP
after every flush (``flush_interval_s``): a recorder killed with SIGKILL leaves a file that
rosbags and ``ros2 bag play`` read up to the last flush. SIGINT / SIGTERM only ask for a stop
(:class:`gp3_ros.recording.StopRequest`): a timer of the spin loop sees it between two messages
and the recording is closed there with the ``rosbag2`` metadata, so a stop never lands halfway
through a flush. A recorder started again on the output of one that died (a respawn) continues
into a new file of the same recording and logs the missing time span (also in the state file,
:func:`gp3_ros.recording.state_path`).
"""

from __future__ import annotations

import json
import sys
import time

import rclpy

from gp3_ros.nodes import common
from gp3_ros.nodes import contract as C
from gp3_ros.nodes.common import Gp3Node, message_class, node_main, qos

#: subscription queue per topic: the recorder may fall behind by this many messages of a topic
RECORD_DEPTH = 200
#: how often the spin loop looks at a stop request (s)
STOP_CHECK_S = 0.05


class RecorderNode(Gp3Node):
    def __init__(self) -> None:
        super().__init__("recorder_node")
        # mcap (via gp3_ros.recording): loaded on first use, not at import
        from gp3_ros.recording import BagRecorder, StopRequest, TopicSpec, qos_yaml, select_topics

        p = self.params
        names = select_topics([t.name for t in C.TOPICS], p.topics, [p.exclude])
        topics = [C.topic(n) for n in names]
        specs = [TopicSpec(t.name, t.type_name, qos_yaml(t.reliability, t.durability, t.depth))
                 for t in topics]
        self.stop = StopRequest()  # replaces the KeyboardInterrupt of SIGINT
        self.bag = BagRecorder(p.output, specs, compression=p.compression,
                               chunk_size=p.chunk_size_kb * 1024,
                               flush_interval_s=p.flush_interval_s,
                               max_bag_size=p.max_bag_size,
                               max_bag_duration_s=p.max_bag_duration,
                               log=self.get_logger().warning)
        self.failed: str | None = None
        for t in topics:
            on_message = self._callback(t.name)
            if common.CALLBACK_TIMES is not None:
                on_message = common.CALLBACK_TIMES.wrap(self.get_name(), t.name, on_message,
                                                        with_info=True)
            self.create_subscription(message_class(t.type_name), t.name, on_message,
                                     qos(t, depth=RECORD_DEPTH), raw=True)
        self.create_timer(p.flush_interval_s, self._flush_idle)
        self.create_timer(STOP_CHECK_S, self._check_stop)
        self.get_logger().info(f"recording {len(topics)} topics to {p.output} "
                               f"({p.compression})")

    def _callback(self, name: str):
        def on_message(data: bytes, info) -> None:
            if self.failed is not None:
                return
            received = info.get("received_timestamp") or time.time_ns()
            sent = info.get("source_timestamp") or received
            try:
                self.bag.write(name, data, received, sent)
            except OSError as e:  # a full disk: keep what is on disk, stop, say why
                self._fail(e)
        return on_message

    def _fail(self, e: OSError) -> None:
        self.failed = f"{self.params.output}: {e.strerror or e}"
        self.get_logger().error(f"recording stopped: {self.failed}")
        self.finish(1)

    def _flush_idle(self) -> None:
        """Flush on a quiet topic set too (write() flushes on its own while messages flow)."""
        if self.failed is None:
            try:
                self.bag.flush()
            except OSError as e:
                self._fail(e)

    def _check_stop(self) -> None:
        """Between two callbacks: the stop rclpy's own SIGINT handler would make (the context
        shut down, so a container's executor ends too), minus its KeyboardInterrupt."""
        if self.stop.requested and not self.finished.done():
            self.finish(0)
            rclpy.try_shutdown(context=self.context)

    def close(self) -> None:
        try:
            self.bag.close()
        except OSError as e:
            print(f"recorder_node: error: closing {self.params.output}: {e.strerror or e}",
                  file=sys.stderr)
            self.exit_code = self.exit_code or 1
            return
        finally:
            self.stop.restore()
        # the ROS context may be shut down already: plain stderr, not rosout
        counts = self.bag.topic_counts()
        print(f"recorder_node: closed {self.params.output}: {sum(counts.values())} messages in "
              f"{len(self.bag.closed_files)} file(s); topic_counts "
              f"{json.dumps(counts, sort_keys=True)}", file=sys.stderr)


main = node_main(RecorderNode, "recorder_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
