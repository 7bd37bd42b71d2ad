"""Start real node processes (what `ros2 run` starts) and watch topics from a private context."""
from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from functools import cache
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
INSTALL = ROOT / "ros_ws" / "install"


@cache
def _sourced_env() -> tuple[tuple[str, str], ...]:
    """The environment after `source ros_ws/install/setup.bash` (computed once)."""
    setup = INSTALL / "setup.bash"
    if not setup.is_file():
        raise RuntimeError(f"{setup} missing: run `make setup` first")
    out = subprocess.run(
        ["bash", "-c", f"source {setup} >/dev/null && env -0"], check=True, capture_output=True
    ).stdout
    pairs = [item.split("=", 1) for item in out.decode().split("\0") if "=" in item]
    return tuple((k, v) for k, v in pairs)


def node_env(domain: int, extra: dict[str, str] | None = None) -> dict[str, str]:
    """Sourced workspace env on `domain`, loopback only."""
    from ros_domain import loopback_env

    env = loopback_env(domain, dict(_sourced_env()))
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    if extra:
        env.update(extra)
    return env


def executable(pkg: str, exe: str) -> Path:
    path = INSTALL / pkg / "lib" / pkg / exe
    if not path.is_file():
        raise RuntimeError(f"{path} missing: run `make setup` (colcon build) first")
    return path


class NodeProcess:
    """One node process: `install/<pkg>/lib/<pkg>/<exe> --ros-args -p k:=v ...`, logged to a file."""

    def __init__(self, pkg: str, exe: str, domain: int, log_dir: Path, params: dict[str, Any] | None = None,
                 args: Iterable[str] = (), extra_env: dict[str, str] | None = None) -> None:
        self.name = exe
        self.log_path = log_dir / f"{exe}.log"
        cmd = [str(executable(pkg, exe)), *args]
        if params:
            cmd += ["--ros-args"]
            for k, v in params.items():
                cmd += ["-p", f"{k}:={_param(v)}"]
        self._log = open(self.log_path, "w", encoding="utf-8")  # noqa: SIM115
        self.proc = subprocess.Popen(cmd, env=node_env(domain, extra_env), stdout=self._log,
                                     stderr=subprocess.STDOUT, start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(encoding="utf-8", errors="replace")

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5)


def _param(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, list | tuple):
        return "[" + ",".join(_param(x) for x in v) + "]"
    return str(v)


class TopicProbe:
    """A node in a private rclpy Context that records messages and calls services, spun in a thread."""

    def __init__(self, domain: int, name: str = "probe") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.messages: dict[str, list[Any]] = defaultdict(list)
        self._lock = threading.Lock()
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:
                if not self._running:
                    return
                raise

    def subscribe(self, topic: str, msg_type: Any, qos: Any = 10) -> None:
        def cb(msg: Any, topic: str = topic) -> None:
            with self._lock:
                self.messages[topic].append(msg)

        self.node.create_subscription(msg_type, topic, cb, qos)

    def latest(self, topic: str) -> Any:
        with self._lock:
            msgs = self.messages.get(topic) or []
            return msgs[-1] if msgs else None

    def count(self, topic: str) -> int:
        with self._lock:
            return len(self.messages.get(topic) or [])

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str = "condition") -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 10.0) -> Any:
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f"service {name} not available after {timeout} s")
        future = client.call_async(request)
        end = time.monotonic() + timeout
        while not future.done() and time.monotonic() < end:
            time.sleep(0.02)
        if not future.done():
            raise AssertionError(f"service {name} did not answer in {timeout} s")
        return future.result()

    def close(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.node.destroy_node()
        self.context.try_shutdown()
