"""What several packages share, without ROS: geometry, scenarios, the world model and its grid search,
the QR payload format and the JSON protocols of the node graph."""
