"""The one rclpy adapter of the nodes: QoS profiles (`qos`), message codecs (`conversions`), the
parameter declaration (`params`), the error type (`errors`) and the main loop (`node.run_node`).

Layered on `subgoal_common` (the ROS-free shared code) and below every node package.
"""
