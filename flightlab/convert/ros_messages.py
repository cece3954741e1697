"""The standard ROS 2 messages a conversion adds beside the PX4 topics, and their encoders.

``rcl_interfaces/msg/Log`` on ``/rosout`` carries the ULog's logged messages (Foxglove's Log
panel and ``ros2 bag`` read it); ``tf2_msgs/msg/TFMessage``, ``geometry_msgs/msg/PoseStamped`` and
``nav_msgs/msg/Path`` carry the vehicle pose in ENU/FLU for 3-D views. Definitions are as in
ROS 2 (Humble and later), constants and comments left out.
"""
from __future__ import annotations

from functools import cache

SEPARATOR = "=" * 80

_BASE = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
}

MESSAGES = {
    "rcl_interfaces/msg/Log": ("builtin_interfaces/Time stamp\nuint8 level\nstring name\nstring msg\n"
                               "string file\nstring function\nuint32 line\n", ["builtin_interfaces/Time"]),
    "tf2_msgs/msg/TFMessage": ("geometry_msgs/TransformStamped[] transforms\n",
                               ["geometry_msgs/TransformStamped", "std_msgs/Header", "builtin_interfaces/Time",
                                "geometry_msgs/Transform", "geometry_msgs/Vector3", "geometry_msgs/Quaternion"]),
    "geometry_msgs/msg/PoseStamped": (_BASE["geometry_msgs/PoseStamped"],
                                      ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose",
                                       "geometry_msgs/Point", "geometry_msgs/Quaternion"]),
    "nav_msgs/msg/Path": ("std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
                          ["std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseStamped",
                           "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion"]),
}
"""Message type -> (its own definition, the types it uses)."""

ROS_LOG_LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "ERROR": 40, "FATAL": 50}


def definition(name: str) -> str:
    """The concatenated ``ros2msg`` text of a message type (its own fields, then every type used)."""
    own, used = MESSAGES[name]
    return own + "".join(f"{SEPARATOR}\nMSG: {dep}\n{_BASE[dep]}" for dep in used)


@cache
def encoder(name: str):
    """A function encoding a message given as nested dicts into CDR bytes."""
    from mcap_ros2._dynamic import serialize_dynamic

    return serialize_dynamic(name, definition(name))[name]


def ros_time(us: int) -> dict[str, int]:
    """A ``builtin_interfaces/Time`` of a timestamp in microseconds."""
    return {"sec": int(us // 1_000_000), "nanosec": int(us % 1_000_000) * 1000}
