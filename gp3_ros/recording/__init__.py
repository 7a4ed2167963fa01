"""rosbag2-compatible MCAP recording in pure Python (no rosbag2, no rclpy).

:class:`McapBagWriter` writes what rosbag2's MCAP storage writes (profile ``ros2``, ``ros2msg``
schemas with their dependencies, ``cdr`` channels with ``offered_qos_profiles`` and
``topic_type_hash``, zstd / lz4 chunk compression, the ``rosbag2`` metadata record at close) and
leaves a complete file after every flush, so a recorder that is killed leaves a file readable up
to the last flush. :class:`BagRecorder` is a recording (one file, or a split rosbag2 bag
directory, continued after its recorder died); :mod:`gp3_ros.recording.info` reads one back for
``gp3 bag info``, :mod:`gp3_ros.recording.render` turns one into a video.
"""

from gp3_ros.recording.bag import BagRecorder, TopicSpec, read_state, select_topics, state_path
from gp3_ros.recording.msgdefs import message_definition, type_hash
from gp3_ros.recording.stop import StopRequest
from gp3_ros.recording.writer import COMPRESSIONS, McapBagWriter, qos_yaml

__all__ = ["BagRecorder", "COMPRESSIONS", "McapBagWriter", "StopRequest", "TopicSpec",
           "message_definition", "qos_yaml", "read_state", "select_topics", "state_path",
           "type_hash"]
