"""Bag tools: record and play rosbag2 bags (MCAP or SQLite3) without rosbag2, via rosbags and rclpy.

Modules: ``qos`` (offered QoS <-> rosbag2 metadata), ``msgtypes`` (type names, classes, definitions),
``writer`` (crash-tolerant MCAP writer), ``reader`` (bags, bare files and truncated recordings),
``recorder`` and ``player`` (rclpy nodes), ``cli`` (``subgoal-bag``).
"""
