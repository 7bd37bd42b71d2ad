"""Process plumbing shared by record and play: a private rclpy context and clean SIGINT/SIGTERM stops."""
from __future__ import annotations

import signal
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from types import FrameType
from typing import Any


@contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[threading.Event]:
    """Set ``stop`` on SIGINT/SIGTERM (instead of KeyboardInterrupt) inside the block."""

    def handler(_signum: int, _frame: FrameType | None) -> None:
        stop.set()

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextmanager
def ros_node(name: str, ros_args: Sequence[str], use_sim_time: bool = False) -> Iterator[Any]:
    """A node in its own rclpy context (rclpy's signal handlers off); shut down on exit.

    ``ros_args`` are what followed ``--ros-args`` on the command line (remaps, parameters).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    args = ["subgoal-bag", *(["--ros-args", *ros_args] if ros_args else [])]
    rclpy.init(args=args, context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        overrides = [Parameter("use_sim_time", value=True)] if use_sim_time else None
        node = rclpy.create_node(name, context=context, parameter_overrides=overrides)
        yield node
    finally:
        if node is not None:
            node.destroy_node()
        context.try_shutdown()


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``[..., '--ros-args', ...]`` -> (our arguments, ROS arguments)."""
    argv = list(argv)
    if "--ros-args" not in argv:
        return argv, []
    i = argv.index("--ros-args")
    rest = argv[i + 1 :]
    if "--" in rest:
        j = rest.index("--")
        return argv[:i] + rest[j + 1 :], rest[:j]
    return argv[:i], rest
