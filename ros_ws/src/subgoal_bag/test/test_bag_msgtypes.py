"""Type names, message classes and the definitions stored in bags."""
from __future__ import annotations

from pathlib import Path

import pytest
from sensor_msgs.msg import LaserScan
from subgoal_bag.msgtypes import (
    MessageDefinitions,
    UnknownMessageTypeError,
    import_message_type,
    normalize_type_name,
)

# What rclpy's graph API reports for a Jazzy sensor_msgs/msg/LaserScan publisher (topic_type_hash).
LASERSCAN_RIHS01 = "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828"


@pytest.mark.parametrize(("given", "full"), [
    ("sensor_msgs/msg/LaserScan", "sensor_msgs/msg/LaserScan"),
    ("sensor_msgs/LaserScan", "sensor_msgs/msg/LaserScan"),
    ("sensor_msgs::msg::dds_::LaserScan_", "sensor_msgs/msg/LaserScan"),
    (" std_msgs/String ", "std_msgs/msg/String"),
    ("rcl_interfaces/srv/GetParameters_Event", "rcl_interfaces/srv/GetParameters_Event"),
])
def test_normalize(given: str, full: str) -> None:
    assert normalize_type_name(given) == full


@pytest.mark.parametrize("bad", ["", "LaserScan", "a/b/c/d", "sensor_msgs/msg/", "1pkg/msg/X", "a b/msg/C"])
def test_normalize_rejects(bad: str) -> None:
    with pytest.raises(ValueError, match="not a ROS 2 message type name"):
        normalize_type_name(bad)


def test_import() -> None:
    assert import_message_type("sensor_msgs/msg/LaserScan") is LaserScan
    assert import_message_type("sensor_msgs/LaserScan") is LaserScan
    event = import_message_type("rcl_interfaces/srv/GetParameters_Event")
    assert event.__name__ == "GetParameters_Event"


@pytest.mark.parametrize(("name", "why"), [
    ("nonexistent_msgs/msg/Thing", "cannot import nonexistent_msgs.msg"),
    ("std_msgs/msg/NoSuchType", "no NoSuchType in std_msgs.msg"),
    ("garbage", "not a ROS 2 message type name"),
])
def test_import_unknown(name: str, why: str) -> None:
    with pytest.raises(UnknownMessageTypeError, match=why):
        import_message_type(name)


def test_definitions_match_rosbag2() -> None:
    """The stored hash equals rclpy's type hash (what rosbag2 stores); the msgdef is ros2msg text."""
    defs = MessageDefinitions()
    msgdef, rihs = defs.definition("sensor_msgs/msg/LaserScan")
    assert rihs == LASERSCAN_RIHS01
    assert msgdef.startswith("std_msgs/Header header\n") and "MSG: std_msgs/Header" in msgdef
    # the announced hash wins; unknown types get an empty definition
    assert defs.definition("sensor_msgs/msg/LaserScan", "RIHS01_" + "1" * 64)[1] == "RIHS01_" + "1" * 64
    assert defs.definition("nonexistent_msgs/msg/Thing") == ("", "")


def test_definitions_from_share_msg_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Types outside rosbags' store are read from share/<pkg>/msg/*.msg on AMENT_PREFIX_PATH."""
    share = tmp_path / "share" / "my_msgs" / "msg"
    share.mkdir(parents=True)
    (share / "Inner.msg").write_text("float64 x\n")
    (share / "Outer.msg").write_text("std_msgs/Header header\nmy_msgs/Inner[] items\n")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    msgdef, rihs = MessageDefinitions().definition("my_msgs/msg/Outer")
    assert "my_msgs/Inner[] items" in msgdef and "MSG: my_msgs/Inner" in msgdef
    assert rihs.startswith("RIHS01_")
