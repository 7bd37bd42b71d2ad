"""The demo runner (`subgoal-demo`): the whole node graph on one scenario, its evaluation and pictures.

- `summary`: pure functions from recorded messages (as plain records) to `summary.json`, shared
  by the live runner and `subgoal-bag analyse`;
- `messages`: ROS messages (live or deserialized from a bag) -> those records;
- `plotting`: `trajectory.png` and `--at` snapshots (like the paper's Fig. 8);
- `processes`, `watch`, `library`, `run`: starting and stopping the node processes, watching
  the run from a private rclpy context, the subgoal library on first use, and the CLI.
"""
