"""recorder_node: records topics of the contract to a rosbag2-compatible MCAP file.

Subscribes to each chosen topic with its contract QoS and takes the messages serialised (no
decoding), logging them with the receive time and the sender's source time. The file stays a
complete MCAP after every flush (``flush_interval_s``): a recorder killed with SIGKILL leaves a
file that rosbags and ``ros2 bag play`` read up to the last flush; Ctrl-C / SIGTERM closes it with
the ``rosbag2`` metadata.
"""

from __future__ import annotations

import sys
import time

from gp3_ros.nodes import contract as C
from gp3_ros.nodes.common import Gp3Node, message_class, node_main, qos


#: subscription queue per topic: the recorder may fall behind by this many messages of a topic
RECORD_DEPTH = 200


class RecorderNode(Gp3Node):
    def __init__(self) -> None:
        super().__init__("recorder_node")
        from gp3_ros.recording import McapBagWriter, qos_yaml

        p = self.params
        names = [t.name for t in C.TOPICS] if p.topics == ["*"] else p.topics
        topics = [C.topic(n) for n in names]
        self.writer = McapBagWriter(p.output, p.chunk_size_kb * 1024, p.flush_interval_s)
        self.counts = {t.name: 0 for t in topics}
        for t in topics:
            self.writer.add_topic(t.name, t.type_name,
                                  qos_yaml(t.reliability, t.durability, t.depth))
            self.create_subscription(message_class(t.type_name), t.name, self._callback(t.name),
                                     qos(t, depth=RECORD_DEPTH), raw=True)
        self.create_timer(p.flush_interval_s, self._flush_idle)
        self.get_logger().info(f"recording {len(topics)} topics to {p.output}")

    def _callback(self, name: str):
        def on_message(data: bytes, info) -> None:
            received = info.get("received_timestamp") or time.time_ns()
            sent = info.get("source_timestamp") or received
            self.writer.write(name, data, received, sent)
            self.counts[name] += 1
        return on_message

    def _flush_idle(self) -> None:
        """Flush on a quiet topic set too (write() flushes on its own while messages flow)."""
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
        # the ROS context may be shut down already (Ctrl-C): plain stderr, not rosout
        print(f"recorder_node: closed {self.params.output}: {self.writer.message_count} "
              "messages", file=sys.stderr)


main = node_main(RecorderNode, "recorder_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
