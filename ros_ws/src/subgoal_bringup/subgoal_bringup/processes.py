"""Node processes for the demo: what `ros2 run <pkg> <exe>` starts, on a private loopback domain.

Each node is `ros_ws/install/<pkg>/lib/<pkg>/<exe> --ros-args -p k:=v ...` with the sourced
workspace environment, its own session (a terminal's Ctrl-C reaches only the runner, which
then stops the nodes in order) and its output in `<out>/logs/<exe>.log`. The domain is claimed
with the repository's `tools/ros_domain.py` (the same lock files as the tests), so parallel
runs and test sessions never share a domain; DDS stays on loopback.
"""
from __future__ import annotations

import contextlib
import importlib.util
import os
import resource
import signal
import subprocess
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import IO, Any


class SetupError(Exception):
    """The repository or workspace is not in a state to run the demo; str() is one line."""


def repo_root() -> Path:
    """The repository this package lives in (`SUBGOAL_REPO` overrides): where `tools/`, `config/`,
    `ros_ws/`, `libraries/` and `runs/` are."""
    env = os.environ.get("SUBGOAL_REPO")
    candidates = [Path(env)] if env else []
    candidates += [*list(Path(__file__).resolve().parents), Path.cwd(), *Path.cwd().parents]
    for c in candidates:
        if (c / "tools" / "ros_domain.py").is_file() and (c / "ros_ws").is_dir():
            return c
    raise SetupError("cannot find the repository (tools/ros_domain.py); run from it or set SUBGOAL_REPO")


def ros_domain_module(root: Path) -> ModuleType:
    """The repository's `tools/ros_domain.py` (claim_domain, loopback_env), imported by path."""
    path = root / "tools" / "ros_domain.py"
    spec = importlib.util.spec_from_file_location("subgoal_tools_ros_domain", path)
    if spec is None or spec.loader is None:
        raise SetupError(f"{path}: cannot import")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def sourced_env(install: Path, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment after `source <install>/setup.bash` (as a ROS user's shell has it)."""
    setup = install / "setup.bash"
    if not setup.is_file():
        raise SetupError(f"{setup} missing: run `make setup` first")
    out = subprocess.run(["bash", "-c", f'source "{setup}" >/dev/null && env -0'], check=True,
                         capture_output=True, env=dict(os.environ if base is None else base)).stdout
    pairs = [item.split("=", 1) for item in out.decode().split("\0") if "=" in item]
    return {k: v for k, v in pairs}


def executable(install: Path, pkg: str, exe: str) -> Path:
    """`install/<pkg>/lib/<pkg>/<exe>` (what `ros2 run` starts); SetupError if it is not built."""
    path = install / pkg / "lib" / pkg / exe
    if not path.is_file():
        raise SetupError(f"{path} missing: run `make build` (is the {pkg} {exe} node written yet?)")
    return path


def param_text(value: Any) -> str:
    """A parameter value as `-p name:=<text>` wants it (YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ",".join(param_text(v) for v in value) + "]"
    if isinstance(value, str) and (value == "" or any(c in value for c in " ,:[]{}#'\"")):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


@dataclass(frozen=True)
class NodeSpec:
    """One process of the graph: package, executable, parameters and extra arguments."""

    name: str
    pkg: str
    exe: str
    params: Mapping[str, Any]
    args: Sequence[str] = ()

    def command(self, install: Path) -> list[str]:
        cmd = [str(executable(install, self.pkg, self.exe)), *self.args]
        if self.params:
            cmd.append("--ros-args")
            for k, v in self.params.items():
                cmd += ["-p", f"{k}:={param_text(v)}"]
        return cmd


class ManagedProcess:
    """A started node: its own session, output to a log file; stopped by signal, then SIGKILL."""

    def __init__(self, name: str, command: Sequence[str], env: Mapping[str, str], log_dir: Path) -> None:
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self.command = list(command)
        log_dir.mkdir(parents=True, exist_ok=True)
        self._log: IO[str] = open(self.log_path, "w", encoding="utf-8")  # noqa: SIM115 - lives with the process
        self._log.write("$ " + " ".join(self.command) + "\n")
        self._log.flush()
        self.proc = subprocess.Popen(self.command, env=dict(env), stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.started = time.monotonic()
        self.killed = False

    @classmethod
    def start(cls, spec: NodeSpec, install: Path, env: Mapping[str, str], log_dir: Path) -> ManagedProcess:
        """Start the node of `spec` (its executable in `install`)."""
        return cls(spec.name, spec.command(install), env, log_dir)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def returncode(self) -> int | None:
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(sig)

    def kill(self) -> None:
        """SIGKILL the process group (the node and anything it started)."""
        if self.proc.poll() is None:
            self.killed = True
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                self.proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.proc.wait(5.0)

    def close_log(self) -> None:
        if not self._log.closed:
            self._log.close()

    def tail(self, lines: int = 5) -> str:
        """The last lines of the log (for error messages)."""
        try:
            self._log.flush()
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
        except (OSError, ValueError):
            return ""
        return "\n".join(text.rstrip().splitlines()[-lines:])


def stop_processes(procs: Iterable[ManagedProcess], timeout_s: float, sig: int = signal.SIGINT,
                   dump_s: float = 2.0) -> dict[str, dict[str, Any]]:
    """Signal all at once, wait up to `timeout_s` for all, then SIGABRT the stragglers (a Python
    process started with PYTHONFAULTHANDLER=1 writes every thread's stack to its log: the reason it
    hung) and SIGKILL what is still alive `dump_s` later.

    Returns name -> {"pid", "end"}: how it ended ("exit 0", "exit 1", "killed (SIGABRT, then SIGKILL, ...)")."""
    procs = list(procs)
    for p in procs:
        p.signal(sig)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and any(p.alive() for p in procs):
        time.sleep(0.05)
    stragglers = [p for p in procs if p.alive()]
    for p in stragglers:
        with contextlib.suppress(OSError, AttributeError):
            resource.prlimit(p.pid, resource.RLIMIT_CORE, (0, 0))  # the stack, not a core file in its cwd
        p.signal(signal.SIGABRT)
    end = time.monotonic() + dump_s
    while time.monotonic() < end and any(p.alive() for p in stragglers):
        time.sleep(0.05)
    out: dict[str, dict[str, Any]] = {}
    for p in procs:
        if p in stragglers:
            p.kill()
            how = f"killed (SIGABRT, then SIGKILL, after {timeout_s:g} s; stacks in its log)"
        else:
            how = "killed" if p.killed else f"exit {p.returncode()}"
        out[p.name] = {"pid": p.pid, "end": how}
        p.close_log()
    return out
