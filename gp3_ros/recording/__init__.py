"""rosbag2-compatible MCAP recording in pure Python (no rosbag2, no rclpy).

:class:`McapBagWriter` writes what rosbag2's MCAP storage writes (profile ``ros2``, ``ros2msg``
schemas with their dependencies, ``cdr`` channels with ``offered_qos_profiles`` and
``topic_type_hash``, the ``rosbag2`` metadata record at close) and flushes a chunk at least every
``flush_interval_s``, so a recorder that is killed leaves a file readable up to the last flush
(:func:`gp3_ros.recording.reader.read_messages` recovers such a file).
"""

from gp3_ros.recording.msgdefs import message_definition, type_hash
from gp3_ros.recording.writer import McapBagWriter, qos_yaml

__all__ = ["McapBagWriter", "message_definition", "qos_yaml", "type_hash"]
