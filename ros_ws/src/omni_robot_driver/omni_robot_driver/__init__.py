"""Pure logic of the driver node (no rclpy): localisation, planning, path following, goals.

The node (`omni_robot_driver.driver_node`) only moves messages in and out of these modules
(through `omni_robot_driver.conversions`), so all of this is testable without ROS.
"""
