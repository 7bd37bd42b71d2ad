"""`run_node`: the one main loop of every node executable.

init, build the node, spin; Ctrl-C / SIGTERM (rclpy's signal handlers shut the context down)
end it cleanly with exit code 0; an `InputError` while the node is built (a bad parameter,
scenario, file) prints one line `<name>: error: <reason>` and returns 2, never a traceback.
The middleware's teardown is bounded: if `destroy_node` and the context's shutdown have not
returned `TEARDOWN_S` after the spin ended, the process writes faulthandler's "Timeout (0:00:08)!"
and every thread's Python stack to stderr and exits 1 (a rare hang inside rclpy's `destroy_node`,
seen once in CI, would otherwise keep the process until its launcher kills it).
Each executable's main is then

    def main(args: list[str] | None = None) -> int:
        return run_node(DriverNode, args, "driver")
"""
from __future__ import annotations

import faulthandler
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
TEARDOWN_S = 8.0  # wall s for destroy_node + shutdown; the demo runner waits 15 s before SIGABRT
TEARDOWN_HUNG = f"Timeout (0:00:{int(TEARDOWN_S):02d})!"  # faulthandler's first line when the teardown hangs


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
        _teardown(node)
    return 0


def _teardown(node: Node | None) -> None:
    """Destroy the node and shut rclpy down, or exit 1 after `TEARDOWN_S`.

    The hang (once in CI, in `destroy_when_not_in_use`, inside rcl's node finalisation; cause not
    found) happens in a binding that does not release the GIL, so a Python thread or a signal
    handler could not end it: faulthandler's watchdog is a C thread that needs no GIL; it writes
    every thread's stack and calls _exit(1)."""
    faulthandler.dump_traceback_later(TEARDOWN_S, exit=True, file=sys.stderr)
    try:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    finally:
        faulthandler.cancel_dump_traceback_later()
