"""What starts the whole node graph: the demo runner (`subgoal-demo`) and, in `launch/`, the launch file.

- `processes`, `watch`, `library`, `run`: starting and stopping the node processes, watching
  the run from a private rclpy context, the subgoal library on first use, and the CLI. The
  evaluation of the run (records, `summary.json`, pictures) is `subgoal_evaluation`'s.
"""
