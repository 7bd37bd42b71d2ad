"""The container image's recipe (docker/Dockerfile, built by `make image`) read without building it.

`make test-image` builds the image and runs the demo in it (minutes; its own command,
docs/testing.md); these checks are the fast part: what the recipe copies exists, it installs the
hashed requirements and builds the workspace, the product runs as a non-root user through the
entrypoint with loopback-only DDS, and the documented runs publish the Foxglove port on 127.0.0.1 only.
"""
from __future__ import annotations

import ast
import os
import re
import subprocess
from pathlib import Path

from dockerfile import dockerfile_instructions

ROOT = Path(__file__).resolve().parents[1]
DOCKER = ROOT / "docker"


def _stages() -> list[list[tuple[str, str]]]:
    """docker/Dockerfile's instructions as (keyword, rest), one list per stage (the ARGs before the
    first FROM in a stage of their own)."""
    stages: list[list[tuple[str, str]]] = [[]]
    for ins in dockerfile_instructions(DOCKER / "Dockerfile"):
        word, _, rest = ins.partition(" ")
        if word == "FROM":
            stages.append([])
        stages[-1].append((word, rest))
    return stages


def _env(stage: list[tuple[str, str]]) -> dict[str, str]:
    env: dict[str, str] = {}
    for word, rest in stage:
        if word == "ENV":
            for pair in rest.split():
                key, _, value = pair.partition("=")
                env[key] = value
    return env


def test_image_copies_what_exists_and_installs_the_hashed_requirements() -> None:
    preamble, build, final = _stages()
    assert preamble == [("ARG", "BASE=python:3.11-slim-bookworm")]
    assert build[0] == ("FROM", "${BASE} AS build") and final[0] == ("FROM", "${BASE}")
    copied: list[str] = []
    for word, rest in build + final:
        if word == "COPY" and not rest.startswith("--from="):
            *sources, _dest = rest.split()
            for src in sources:
                assert (ROOT / src).exists(), src
                copied.append(src)
    # subgoal-demo's repository layout (processes.repo_root, ros_domain.FASTDDS_PROFILE) and the wrappers
    for needed in ("requirements.txt", "ros_ws/src", "ros_ws/fallback", "tools/ros_domain.py", "tools/venv_wrappers.py",
                   "config", "docker/entrypoint.sh"):
        assert needed in copied, needed
    runs = " ".join(rest for word, rest in build if word == "RUN")
    assert "pip install -q --require-hashes -r /tmp/requirements.txt" in runs
    # as make build: the wheels' prefix, the tf2_msgs fallback where tf2_msgs does not import
    assert "AMENT_PREFIX_PATH=/opt/venv CMAKE_PREFIX_PATH=/opt/venv" in runs
    assert "colcon --log-base /tmp/colcon-log build --build-base /tmp/colcon-build --base-paths src $fallback" in runs
    assert "--paths fallback/tf2_msgs" in runs and (ROOT / "ros_ws" / "fallback" / "tf2_msgs" / "package.xml").is_file()
    assert "apt-get install -y -q --no-install-recommends cmake make g++" in runs
    assert "tools/venv_wrappers.py --workspace ros_ws --venv /opt/venv" in runs
    # the final stage takes only the venv and the installed workspace, nothing of the build's files
    assert [rest for word, rest in final if word == "COPY" and rest.startswith("--from=")] == [
        "--from=build /opt/venv /opt/venv", "--from=build /subgoal /subgoal"]


def test_image_runs_the_demo_as_a_user_on_loopback_with_volumes() -> None:
    final = _stages()[-1]
    env = _env(final)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    for key in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        assert env[key] == "/subgoal/config/fastdds_localhost.xml"
    assert env["SUBGOAL_REPO"] == "/subgoal" and env["PATH"].startswith("/opt/venv/bin:")
    users = [rest for word, rest in final if word == "USER"]
    assert users == ["subgoal"]
    useradd = next(rest for word, rest in final if word == "RUN" and "useradd" in rest)
    assert "--uid 1000" in useradd and "chown subgoal:subgoal /subgoal/runs /subgoal/libraries" in useradd
    assert ast.literal_eval(next(rest for word, rest in final if word == "VOLUME")) == [
        "/subgoal/runs", "/subgoal/libraries"]
    assert ("ENTRYPOINT", '["/usr/local/bin/subgoal-entrypoint"]') in final
    assert ("COPY", "docker/entrypoint.sh /usr/local/bin/subgoal-entrypoint") in final
    cmd = ast.literal_eval(next(rest for word, rest in final if word == "CMD"))
    from subgoal_bringup.run import build_parser

    build_parser().parse_args(cmd)  # the default arguments are subgoal-demo's


def test_entrypoint_runs_subgoal_demo_with_the_arguments_or_a_command(tmp_path: Path) -> None:
    """The entrypoint with /opt/venv/bin/subgoal-demo replaced by a script that prints its arguments."""
    entry = (DOCKER / "entrypoint.sh").read_text()
    assert os.access(DOCKER / "entrypoint.sh", os.X_OK)
    demo = tmp_path / "subgoal-demo"
    demo.write_text('#!/bin/bash\necho "demo $*"\n')
    demo.chmod(0o755)
    script = tmp_path / "entrypoint.sh"
    script.write_text(entry.replace("/opt/venv/bin/subgoal-demo", str(demo)))

    def run(*args: str) -> str:
        return subprocess.run(["bash", str(script), *args], check=True, capture_output=True, text=True).stdout

    assert run() == "demo \n"
    assert run("--scenario", "field3", "--no-bag") == "demo --scenario field3 --no-bag\n"
    assert run("echo", "another", "command") == "another command\n"


def test_base_recipe_and_build_context() -> None:
    base = (DOCKER / "make_base.sh").read_text()
    assert "debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates bookworm" in base
    assert os.access(DOCKER / "make_base.sh", os.X_OK)
    for script in ("image.sh", "test_image.sh"):
        assert os.access(DOCKER / script, os.X_OK), script
        subprocess.run(["bash", "-n", str(DOCKER / script)], check=True)
    makefile = (ROOT / "Makefile").read_text()
    assert "\nimage:\n\tdocker/image.sh\n" in makefile
    assert "\ntest-image: image\n\tdocker/test_image.sh\n" in makefile
    # the build context never carries the venv, build outputs, runs or libraries
    ignored = set((ROOT / ".dockerignore").read_text().split())
    assert {".git", ".venv", "ros_ws/build", "ros_ws/install", "ros_ws/log", "runs", "libraries"} <= ignored


def test_documented_image_runs_publish_foxglove_on_loopback_only() -> None:
    texts = [(ROOT / "README.md").read_text(), (ROOT / "docs" / "ros.md").read_text(),
             (DOCKER / "Dockerfile").read_text(), (DOCKER / "Dockerfile.ros").read_text()]
    runs = [line for text in texts for line in text.splitlines() if re.search(r"\b(docker|podman) run\b", line)]
    published = [m for line in runs for m in re.findall(r"(?:-p|--publish)[ =](\S+)", line)]
    assert published, "no documented run publishes the Foxglove port"
    for spec in published:
        assert spec.startswith("127.0.0.1:"), spec
    readme = (ROOT / "README.md").read_text()
    assert "make image" in readme and "-p 127.0.0.1:8765:8765" in readme


def test_prune_keeps_what_the_product_imports_and_drops_the_tools() -> None:
    """docker/prune_venv.py on this venv (where requirements.txt is installed, as in the image's build stage)."""
    import sys

    sys.path.insert(0, str(DOCKER))
    import prune_venv

    gone = set(prune_venv.removable(ROOT / "requirements.in"))
    assert {"mypy", "ruff", "pytest", "hypothesis", "colcon-core", "pip-tools", "ros-jazzy-ament-cmake"} <= gone
    kept_roots = set(prune_venv.roots(ROOT / "requirements.in")) - prune_venv.BUILD_AND_CHECK_ROOTS
    assert not gone & kept_roots
    assert not gone & {"pip", "setuptools", "numpy", "ros-rclpy", "pyyaml", "packaging", "typing-extensions"}
    # every build/check root is one requirements.in pins
    assert set(prune_venv.roots(ROOT / "requirements.in")) >= prune_venv.BUILD_AND_CHECK_ROOTS
