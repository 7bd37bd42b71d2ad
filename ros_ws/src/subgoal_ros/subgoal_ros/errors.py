"""The adapter's one error type: `InputError` (defined ROS-free in `subgoal_common.errors`, so the
ROS-free parameter tables and codecs can raise it).

Raised while a node is built (a bad parameter, scenario, file), `run_node` prints it as one
line `<node>: error: <reason>` and exits with code 2; raised by a codec at run time, the node
warns (throttled, by `kind`) and drops the message.
"""
from __future__ import annotations

from subgoal_common.errors import InputError

__all__ = ["InputError"]
