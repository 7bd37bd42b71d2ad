"""`tf_broadcaster`: live /tf and /tf_static where `tf2_msgs` imports: a ROS 2 install, the image, and our
PyPI-wheel venv, where `make setup` builds it from its definition (ros_ws/fallback/tf2_msgs).

    ros2 run subgoal_bringup tf_broadcaster [--ros-args -p use_sim_time:=true]

Publishes `odom -> base_link` per /odom message, `map -> odom` per /robot_pose message (the driver's
localisation; `subgoal_common.frames.TfBuilder`) and once, latched, the sensor mounts on /tf_static,
with the QoS of tf2_ros' broadcasters. Subscriptions and publications are raw CDR through
`subgoal_bag.tf` (the same bytes the bag recorder writes), so the node needs `tf2_msgs` only for
its type support. Without `tf2_msgs` (a venv whose workspace is not built) it says so in one line
and exits 0: the recorder and the Foxglove bridge then are what carry /tf.
"""
from __future__ import annotations

import importlib.util
import sys
from collections.abc import Sequence
from typing import Any

PROG = "tf_broadcaster"
NODE_NAME = "tf_broadcaster"


def tf2_available() -> bool:
    """True where `tf2_msgs` imports (a ROS 2 install, or the built workspace's fallback)."""
    try:
        return importlib.util.find_spec("tf2_msgs") is not None
    except (ImportError, ValueError):
        return False


class TfBroadcaster:
    """The node's wiring: raw /odom and /robot_pose in, raw TFMessage out."""

    def __init__(self, node: Any, tf_msg_type: Any) -> None:
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from subgoal_bag.tf import LOCALISED_TOPIC, ODOM_TOPIC, TF_STATIC_TOPIC, TF_TOPIC, TfCodecError, TfFeed
        from subgoal_ros.qos import LATCHED

        self.node = node
        self.feed = TfFeed.create()
        self._error = TfCodecError
        self.bad = 0
        self.pub = node.create_publisher(tf_msg_type, TF_TOPIC, QoSProfile(depth=100,
                                                                            reliability=ReliabilityPolicy.RELIABLE))
        self.static_pub = node.create_publisher(tf_msg_type, TF_STATIC_TOPIC, LATCHED)
        self.static_pub.publish(TfFeed.static_message(node.get_clock().now().nanoseconds))
        node.create_subscription(Odometry, ODOM_TOPIC, lambda data: self._on(ODOM_TOPIC, data),
                                 qos_profile_sensor_data, raw=True)
        node.create_subscription(PoseStamped, LOCALISED_TOPIC, lambda data: self._on(LOCALISED_TOPIC, data),
                                 QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE), raw=True)

    def _on(self, topic: str, data: bytes) -> None:
        try:
            out = self.feed.feed(topic, data)
        except self._error as exc:
            self.bad += 1
            self.node.get_logger().warning(f"{topic}: unusable message ({exc}); {self.bad} so far",
                                           throttle_duration_sec=10.0)
            return
        if out is not None:
            self.pub.publish(out)  # rclpy publishes serialized bytes as they are


def main(args: Sequence[str] | None = None) -> int:
    """Run the broadcaster until Ctrl-C; 0 at once (one line) where tf2_msgs is not installed."""
    argv = list(sys.argv if args is None else [PROG, *args])
    if not tf2_available():
        print(f"{PROG}: tf2_msgs is not installed here (build ros_ws: make setup): not publishing; the bag "
              "recorder and the Foxglove bridge carry /tf", file=sys.stderr, flush=True)
        return 0
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from tf2_msgs.msg import TFMessage  # type: ignore[import-not-found,unused-ignore]

    rclpy.init(args=argv)
    node = rclpy.create_node(NODE_NAME)
    try:
        TfBroadcaster(node, TFMessage)
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
