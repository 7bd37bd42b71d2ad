"""subgoal-demo without starting anything: options, the node table, the library path, bad input."""
from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest
from subgoal_bringup import run
from subgoal_bringup.library import default_library_path, needs_library
from subgoal_bringup.processes import ManagedProcess, param_text, repo_root, stop_processes
from subgoal_common.scenario import load_scenario
from subgoal_planner.core.library import LIBRARY_SCHEMA

ROOT = Path(__file__).resolve().parents[4]


def options(tmp_path: Path, **kw: object) -> run.RunOptions:
    base: dict[str, object] = dict(scenario=load_scenario("field3"), scenario_param="field3", out=tmp_path / "out",
                                   library=tmp_path / "lib.npz", timeout_s=10.0, real_time_factor=4.0, seed=3,
                                   bag=True, root=ROOT)
    base.update(kw)
    return run.RunOptions(**base)  # type: ignore[arg-type]


def test_node_table(tmp_path: Path) -> None:
    specs = {s.name: s for s in run.node_specs(options(tmp_path))}
    assert list(specs) == ["recorder", "sim", "driver", "perception", "explorer", "executive"]
    # the recorder may take up to a minute after SIGINT for what it has fallen behind on
    # camera frames stored as PNG CompressedImage (issue 18: a field3 bag <= 300 MB)
    assert specs["recorder"].args == ("record", "--all", "--use-sim-time", "--drain-s", "60",
                                      "--compress-images", "png", "-o", str(tmp_path / "out" / "bag"))
    # the simulator is the clock: it refuses use_sim_time; every other node runs on it
    assert "use_sim_time" not in specs["sim"].params
    assert specs["sim"].params == {"scenario": "field3", "seed": 3, "real_time_factor": 4.0}
    for name in ("driver", "perception", "explorer", "executive"):
        assert specs[name].params["use_sim_time"] is True
    assert specs["executive"].params["library"] == str(tmp_path / "lib.npz")
    assert specs["executive"].params["scenario"] == "field3" and specs["executive"].params["seed"] == 3
    assert (specs["sim"].pkg, specs["perception"].pkg, specs["explorer"].pkg) == (
        "omni_robot_sim", "qr_perception", "subgoal_planner")
    cmd = specs["sim"].command(ROOT / "ros_ws" / "install")
    assert cmd[0].endswith("ros_ws/install/omni_robot_sim/lib/omni_robot_sim/sim")
    assert cmd[1:] == ["--ros-args", "-p", "scenario:=field3", "-p", "seed:=3", "-p", "real_time_factor:=4.0"]
    less = run.node_specs(options(tmp_path, bag=False, external=("executive", "driver")))
    assert [s.name for s in less] == ["sim", "perception", "explorer"]


def test_param_text() -> None:
    assert param_text(True) == "true" and param_text(2.5) == "2.5" and param_text([1, 2.0]) == "[1,2.0]"
    assert param_text("field3") == "field3"
    assert param_text("/a b/c.yaml") == "'/a b/c.yaml'" and param_text("") == "''"


def test_library_path_carries_the_content_hash() -> None:
    scen = load_scenario("field3")
    path = default_library_path(ROOT, scen)
    # and the library schema: a library of an older schema is a cache to rebuild, not an error
    assert path == ROOT / "libraries" / f"field3-{scen.content_hash()[:12]}-s{LIBRARY_SCHEMA}.npz"
    assert needs_library(scen)
    assert not needs_library(scen.subset(["A"]))


def test_repo_root() -> None:
    assert repo_root() == ROOT


def one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("subgoal-demo: error: ")
    return err[0]


def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert run.main(["--scenario", "nope"]) == 2
    assert "--scenario" in one_line(capsys)
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\n")
    assert run.main(["--scenario", str(bad)]) == 2
    assert "bad.yaml" in one_line(capsys)
    full = tmp_path / "full"
    full.mkdir()
    (full / "x").write_text("")
    assert run.main(["--out", str(full)]) == 2
    assert "not an empty directory" in one_line(capsys)
    assert run.main(["--library", str(tmp_path / "missing.npz"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in one_line(capsys)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"junk")
    assert run.main(["--library", str(junk), "--out", str(tmp_path / "o")]) == 2
    assert "junk.npz" in one_line(capsys)
    assert run.main(["--timeout-s", "0"]) == 2
    assert run.main(["--external", "nobody"]) == 2
    assert run.main(["--help"]) == 0


def test_stop_processes_signals_then_kills(tmp_path: Path) -> None:
    ignore = "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); print('READY' + '!', flush=True); " \
             "time.sleep(60)"
    # explicit: a process started in the background by a non-interactive shell inherits SIGINT ignored
    polite = "import signal, time; signal.signal(signal.SIGINT, signal.default_int_handler); " \
             "print('READY' + '!', flush=True); time.sleep(60)"
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}
    procs = [ManagedProcess(name, [sys.executable, "-c", code], env, tmp_path / "logs")
             for name, code in (("stubborn", ignore), ("polite", polite))]
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not all("READY!" in p.tail() for p in procs):
        time.sleep(0.05)
    t0 = time.monotonic()
    ended = stop_processes(procs, timeout_s=5.0, sig=signal.SIGINT)
    assert time.monotonic() - t0 < 15
    assert {k: v["end"] for k, v in ended.items()} == {
        "stubborn": "killed (SIGABRT, then SIGKILL, after 5 s; stacks in its log)",
        "polite": f"exit {-signal.SIGINT}"}
    assert ended["polite"]["pid"] == procs[1].pid
    assert not any(p.alive() for p in procs)
    assert (tmp_path / "logs" / "polite.log").read_text().startswith("$ ")
    # where the straggler hung, for the post-mortem
    assert 'File "<string>", line 1' in (tmp_path / "logs" / "stubborn.log").read_text()


@pytest.mark.parametrize(("exploration", "executive", "over"), [
    (None, None, False),
    ({"state": "returning"}, {"state": "done"}, False),
    ({"state": "done"}, None, True),  # no executive in the graph
    ({"state": "done"}, {"state": "done", "recognized": ["A"]}, True),
    ({"state": "done"}, {"state": "idle", "recognized": []}, True),  # nothing found
    ({"state": "done"}, {"state": "idle", "recognized": ["A"]}, False),  # between a failure and a retry
    ({"state": "done"}, {"state": "idle", "recognized": ["A"], "all_at_goal": False}, False),
    ({"state": "done"}, {"state": "idle", "recognized": ["A"], "all_at_goal": True}, True),  # the executive's way
    ({"state": "done"}, {"state": "busy", "recognized": ["A"]}, False),
])
def test_end_condition(exploration: dict[str, object] | None, executive: dict[str, object] | None,
                       over: bool) -> None:
    assert run.finished(exploration, executive) is over


def test_ensure_library_builds_once_and_checks_the_scenario(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    from subgoal_bringup import library
    from subgoal_planner.core.library import LibraryError, load_library

    monkeypatch.setattr(library, "INITIAL_STATES", 3)  # the real build is 2000 per goal set (minutes)
    scen = load_scenario("field3").subset(["B", "C"])
    path = tmp_path / "libs" / "two.npz"
    assert library.ensure_library(path, scen, progress=False) == path
    first = path.stat().st_mtime_ns
    assert load_library(path, scen).header["initial_states"] == 3
    assert "building the subgoal library" in capsys.readouterr().err
    library.ensure_library(path, scen, progress=False)  # there: not built again
    assert path.stat().st_mtime_ns == first
    assert "building" not in capsys.readouterr().err
    with pytest.raises(LibraryError, match="built for scenario"):
        library.ensure_library(path, load_scenario("field3"), progress=False)


def test_foxglove_bridge_and_live_tf_in_the_node_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    specs = {s.name: s for s in run.node_specs(options(tmp_path, foxglove_port=9001, live_tf=True))}
    assert list(specs)[:3] == ["recorder", "foxglove", "sim"] and list(specs)[3] == "tf"
    assert specs["foxglove"].args == ("--port", "9001", "--host", "127.0.0.1", "--use-sim-time")
    assert specs["tf"].params == {"use_sim_time": True} and specs["tf"].exe == "tf_broadcaster"
    # where tf2_msgs does not import (this venv), subgoal-demo does not start the broadcaster
    from subgoal_bringup.tf_broadcaster import main as tf_main
    from subgoal_bringup.tf_broadcaster import tf2_available

    if not tf2_available():
        assert "tf" not in {s.name for s in run.node_specs(options(tmp_path))}
        assert tf_main([]) == 0
        assert "tf2_msgs is not installed here" in capsys.readouterr().err
    assert run.main(["--foxglove", "70000"]) == 2
    assert capsys.readouterr().err.strip() == "subgoal-demo: error: --foxglove 70000: not a TCP port"


def test_the_operators_command_for_an_external_node_is_the_plain_one() -> None:
    """`subgoal-demo --external NODE` prints what an operator types (docs/restart.md): nothing but
    use_sim_time for a node of the graph, the world's parameters for the simulator."""
    from subgoal_bringup.graph import operator_commands

    plain, wrapper = operator_commands("explorer", 42, Path("/repo"))
    assert plain == ("ROS_DOMAIN_ID=42 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
                     "FASTRTPS_DEFAULT_PROFILES_FILE=/repo/config/fastdds_localhost.xml "
                     "ros2 run subgoal_planner explorer --ros-args -p use_sim_time:=true")
    assert wrapper == "ROS_DOMAIN_ID=42 /repo/.venv/bin/explorer --ros-args -p use_sim_time:=true"
    assert operator_commands("driver", 7, Path("/repo"))[0].endswith(
        "ros2 run omni_robot_driver driver --ros-args -p use_sim_time:=true")
    sim = operator_commands("sim", 7, Path("/repo"), {"scenario": "field3", "seed": 2})[1]
    assert sim == "ROS_DOMAIN_ID=7 /repo/.venv/bin/sim --ros-args -p scenario:=field3 -p seed:=2"
