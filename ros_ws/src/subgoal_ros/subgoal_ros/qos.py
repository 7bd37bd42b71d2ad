"""The QoS profiles of every topic of the graph (REP-2003), defined once.

- `LATCHED`: state a late subscriber must get at once (/map, /objects, /driver/status, the
  executive's and explorer's state): reliable, transient local, depth 1 (REP-2003's map profile).
- `EVENTS`: milestones a late subscriber must get all of: reliable, transient local, depth 100.
- `RELIABLE`: commands and streams nothing may drop (/goal_pose, /cmd_vel, /robot_pose): reliable,
  volatile, depth 10.
- `SENSOR`: sensor data (REP-2003: best effort, volatile, depth 5): rclpy's qos_profile_sensor_data.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
EVENTS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
SENSOR: QoSProfile = qos_profile_sensor_data

__all__ = ["EVENTS", "LATCHED", "RELIABLE", "SENSOR"]
