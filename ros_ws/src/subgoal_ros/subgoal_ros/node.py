"""`run_node`: the one main loop of every node executable.

init, build the node, spin; Ctrl-C / SIGTERM (rclpy's signal handlers shut the context down)
end it cleanly with exit code 0; an `InputError` while the node is built (a bad parameter,
scenario, file) prints one line `<name>: error: <reason>` and returns 2, never a traceback.
Each executable's main is then

    def main(args: list[str] | None = None) -> int:
        return run_node(DriverNode, args, "driver")
"""
from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from types import FrameType

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from subgoal_common.errors import InputError

EXIT_USAGE = 2


def _terminate(signum: int, frame: FrameType | None) -> None:
    """SIGTERM ends the node like Ctrl-C (rclpy, chaining to the default action, would kill it: -15)."""
    raise KeyboardInterrupt


def _clean_sigterm() -> None:
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _terminate)


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None, name: str | None = None) -> int:
    """Run the node `factory()` builds until shutdown; the process exit code (0, or 2 on bad input)."""
    label = name or Path(sys.argv[0]).name or "node"
    _clean_sigterm()  # before rclpy.init, so that rclpy's own handler chains to it
    try:
        rclpy.init(args=list(args) if args is not None else None)
    except Exception as exc:  # rcl refuses malformed --ros-args (e.g. `-p x` without :=)
        print(f"{label}: error: bad ROS arguments: {str(exc).splitlines()[0] if str(exc) else exc!r}",
              file=sys.stderr)
        return EXIT_USAGE
    node: Node | None = None
    try:
        node = factory()
        rclpy.spin(node)
    except InputError as exc:
        print(f"{label}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down under the executor (it then fails to build its wait set)
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
