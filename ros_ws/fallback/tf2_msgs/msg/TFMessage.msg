# tf2_msgs/TFMessage as ROS 2 Jazzy defines it (the one message of tf2_msgs our graph sends)
geometry_msgs/TransformStamped[] transforms
