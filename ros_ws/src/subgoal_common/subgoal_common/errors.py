"""The one error type for input a node or tool cannot use (no ROS).

A bad parameter, a malformed message, an unusable file: `InputError`, whose str() is one line
naming the problem (name, field, value) and whose `kind` is a short category for counting and
throttled warnings. Nodes started by `subgoal_ros.node.run_node` print a construction-time
InputError as `<node>: error: <line>` and exit with code 2; at run time they warn (throttled) and
drop the message.
"""
from __future__ import annotations


class InputError(ValueError):
    """Input that cannot be used; str() is the one-line reason, `kind` its category."""

    def __init__(self, message: str, kind: str = "input") -> None:
        super().__init__(message)
        self.kind = kind
