"""`subgoal-bag` in-process: argument handling, info output, recover, error lines."""
from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import String
from subgoal_bag.cli import COMMANDS, main
from subgoal_bag.qos import qos_from_rclpy
from subgoal_bag.runtime import split_ros_args
from subgoal_bag.writer import BagWriter


def make_bag(path: Path, n: int = 12, close: bool = True) -> Path:
    w = BagWriter(path, custom_data={"note": "unit test"})
    conn = w.add_topic("/status", "std_msgs/msg/String", [qos_from_rclpy(qos_profile_sensor_data)])
    for i in range(n):
        w.write(conn, 5 * 10**9 + i * 10**8, serialize_message(String(data=str(i))))
        if i == n // 2:
            w.flush()
    if close:
        w.close()
    else:
        w.flush()
        shutil.copy(w.mcap_path, path.parent / "snapshot.mcap")
        w.abort()
    return path


def test_commands_and_usage(capsys: pytest.CaptureFixture[str]) -> None:
    assert [c.name for c in COMMANDS] == ["record", "play", "info", "recover", "analyse", "check-tf"]
    assert main(["--help"]) == 0
    assert "record" in capsys.readouterr().out
    assert main([]) == 2
    assert main(["play", "x", "--rate", "-1"]) == 2


@pytest.mark.parametrize(("argv", "ours", "ros"), [
    (["play", "b"], ["play", "b"], []),
    (["play", "b", "--ros-args", "-r", "a:=b"], ["play", "b"], ["-r", "a:=b"]),
    (["record", "--ros-args", "-p", "use_sim_time:=true", "--", "--all"], ["record", "--all"],
     ["-p", "use_sim_time:=true"]),
])
def test_split_ros_args(argv: list[str], ours: list[str], ros: list[str]) -> None:
    assert split_ros_args(argv) == (ours, ros)


def test_info_text_and_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make_bag(tmp_path / "bag")
    assert main(["info", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "Storage:    mcap" in out and "Messages:   12" in out and "Duration:   1.100 s" in out
    assert "/status  std_msgs/msg/String        12  best_effort/volatile" in out
    assert "Recovered" not in out and "custom_data note: unit test" in out
    assert main(["info", str(bag / "bag.mcap"), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["topics"][0]["count"] == 12 and data["recovered"] is None
    assert data["topics"][0]["offered_qos_profiles"][0]["reliability"] == "best_effort"


def test_recover_a_killed_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_bag(tmp_path / "live", close=False)
    killed = tmp_path / "killed"
    killed.mkdir()
    shutil.move(tmp_path / "snapshot.mcap", killed / "killed.mcap")
    assert main(["info", str(killed)]) == 0
    assert "Recovered:  killed.mcap: not closed cleanly" in capsys.readouterr().out
    assert main(["recover", str(killed), "-o", str(tmp_path / "fixed")]) == 0
    assert "wrote" in capsys.readouterr().out
    with AnyReader([tmp_path / "fixed"], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        decoded: list[Any] = [r.deserialize(raw, c.msgtype) for c, _, raw in r.messages()]
        assert r.topics["/status"].msgtype == "std_msgs/msg/String"
    assert [m.data for m in decoded] == [str(i) for i in range(12)]


def test_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"subgoal-bag: error: {tmp_path / 'nope'}: no such bag (file or directory does not exist)"]
    assert main(["record", "-o", str(tmp_path)]) == 2
    assert "nothing to record" in capsys.readouterr().err
