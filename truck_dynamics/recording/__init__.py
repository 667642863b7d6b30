"""MCAP recording and reading in the rosbag2 layout (no physics here).

See :mod:`truck_dynamics.recording.mcap_io`.
"""
from .mcap_io import (  # noqa: F401
    McapFormatError,
    McapRecord,
    McapRecorder,
    McapSummary,
    RecorderStats,
    TopicSummary,
    message_definition,
    parameter_event_msg,
    qos_profiles_yaml,
    read_messages,
    repair,
    summarize,
    to_rclpy_message,
    type_hash,
)

__all__ = [
    "McapFormatError",
    "McapRecord",
    "McapRecorder",
    "McapSummary",
    "RecorderStats",
    "TopicSummary",
    "message_definition",
    "parameter_event_msg",
    "qos_profiles_yaml",
    "read_messages",
    "repair",
    "summarize",
    "to_rclpy_message",
    "type_hash",
]
