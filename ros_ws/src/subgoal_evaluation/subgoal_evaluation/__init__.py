"""The evaluation of a run, without ROS: messages -> records, `summary.json`, pictures. The live demo
runner and the bag analysis both use it, so a run and its bag are judged by one implementation."""
