"""The ``foxglove`` profile: the vehicle in ENU/FLU so Foxglove's 3-D panel shows it and its path.

From ``vehicle_local_position`` (NED) and ``vehicle_attitude`` (FRD body to NED) it builds, at
the position samples (at most :data:`POSE_RATE_HZ`):

- ``/tf`` (``tf2_msgs/msg/TFMessage``): the ``map`` -> ``base_link`` transform, ``map`` being
  the local origin in ENU and ``base_link`` the body in FLU (ROS REP 103);
- ``/flightlab/pose`` (``geometry_msgs/msg/PoseStamped``, frame ``map``): the same pose;
- ``/flightlab/path`` and, where the log has position setpoints, ``/flightlab/reference_path``
  (``nav_msgs/msg/Path``): the whole flown and commanded paths, at most :data:`PATH_RATE_HZ`,
  as one message at the first pose, so the full path shows from the start of playback.
"""
from __future__ import annotations

import numpy as np

from flightlab.convert.ros_messages import ros_time
from flightlab.frames import swap_enu_ned_quaternion

POSE_RATE_HZ = 50.0
PATH_RATE_HZ = 10.0
MAP_FRAME, BODY_FRAME = "map", "base_link"


def _decimate(stamps_us: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices keeping at most one sample per 1 / rate_hz."""
    bins = np.floor((stamps_us - stamps_us[0]) * rate_hz / 1e6).astype(np.int64)
    return np.nonzero(np.concatenate([[True], np.diff(bins) > 0]))[0]


def _enu(table, keys) -> np.ndarray:
    north, east, down = (np.asarray(table[k], dtype=np.float64) for k in keys)
    return np.column_stack([east, north, -down])


def _pose(t_us: int, p, q) -> dict:
    return {"header": {"stamp": ros_time(t_us), "frame_id": MAP_FRAME},
            "pose": {"position": {"x": p[0], "y": p[1], "z": p[2]},
                     "orientation": {"w": q[0], "x": q[1], "y": q[2], "z": q[3]}}}


def _path(times, positions, quaternions) -> dict:
    keep = _decimate(times, PATH_RATE_HZ)
    return {"header": {"stamp": ros_time(int(times[0])), "frame_id": MAP_FRAME},
            "poses": [_pose(int(times[k]), positions[k], quaternions[k]) for k in keep]}


def pose_messages(tables: dict) -> list[tuple[str, str, np.ndarray, list[dict]]]:
    """(topic, message type, timestamps [us], messages) of the profile's channels.

    Parameters
    ----------
    tables : dict
        (ULog topic, instance) -> columns as pyulog names them.
    """
    position = tables.get(("vehicle_local_position", 0))
    if position is None or not len(position["timestamp"]):
        return []
    t = np.asarray(position["timestamp"], dtype=np.int64)
    keep = np.nonzero(np.isfinite(_enu(position, "xyz")).all(axis=1))[0]
    keep = keep[_decimate(t[keep], POSE_RATE_HZ)] if len(keep) else keep
    if not len(keep):
        return []
    t, p = t[keep], _enu(position, "xyz")[keep]
    attitude = tables.get(("vehicle_attitude", 0))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    if attitude is not None and len(attitude["timestamp"]):
        ta = np.asarray(attitude["timestamp"], dtype=np.int64)
        idx = np.clip(np.searchsorted(ta, t, side="right") - 1, 0, len(ta) - 1)
        q_ned = np.column_stack([np.asarray(attitude[f"q[{i}]"], dtype=np.float64)[idx] for i in range(4)])
        q = swap_enu_ned_quaternion(q_ned)
        q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    transforms = [{"transforms": [{"header": {"stamp": ros_time(int(ti)), "frame_id": MAP_FRAME},
                                   "child_frame_id": BODY_FRAME,
                                   "transform": {"translation": {"x": pi[0], "y": pi[1], "z": pi[2]},
                                                 "rotation": {"w": qi[0], "x": qi[1], "y": qi[2], "z": qi[3]}}}]}
                  for ti, pi, qi in zip(t, p, q)]
    poses = [_pose(int(ti), pi, qi) for ti, pi, qi in zip(t, p, q)]
    out = [("/tf", "tf2_msgs/msg/TFMessage", t, transforms),
           ("/flightlab/pose", "geometry_msgs/msg/PoseStamped", t, poses),
           ("/flightlab/path", "nav_msgs/msg/Path", t[:1], [_path(t, p, q)])]
    setpoint = tables.get(("trajectory_setpoint", 0))
    if setpoint is not None and "position[0]" in setpoint:
        ts = np.asarray(setpoint["timestamp"], dtype=np.int64)
        ps = _enu(setpoint, ("position[0]", "position[1]", "position[2]"))
        ok = np.isfinite(ps).all(axis=1)
        if ok.any():
            identity = np.tile([1.0, 0.0, 0.0, 0.0], (int(ok.sum()), 1))
            out.append(("/flightlab/reference_path", "nav_msgs/msg/Path", t[:1],
                        [_path(ts[ok], ps[ok], identity)]))
    return out
