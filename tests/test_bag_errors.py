"""Bad input to the installed `subgoal-bag`: one `subgoal-bag: error:` line naming the file, exit code 2."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosnodes import executable, node_env
from std_msgs.msg import String
from subgoal_bag.writer import BagWriter

pytestmark = [pytest.mark.node, pytest.mark.topic]


def cli(domain: int, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(executable("subgoal_bag", "subgoal-bag")), *args], env=node_env(domain),
                          capture_output=True, text=True, timeout=60, check=False)


def assert_one_error_line(res: subprocess.CompletedProcess[str], *needles: str) -> str:
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith("subgoal-bag: error: "), lines[0]
    assert "Traceback" not in res.stderr and res.stdout == ""
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@pytest.fixture
def bags(tmp_path: Path) -> dict[str, Path]:
    good = tmp_path / "good"
    w = BagWriter(good)
    ok = w.add_topic("/ok", "std_msgs/msg/String", [])
    for i in range(5):
        w.write(ok, 10**9 + i * 10**8, serialize_message(String(data=str(i))))
    w.close()
    weird = tmp_path / "weird"
    w = BagWriter(weird)
    conn = w.add_topic("/weird", "nonexistent_msgs/msg/Thing", [])
    w.write(conn, 10**9, b"\x00\x01\x00\x00\x00\x00\x00\x00")
    ok = w.add_topic("/ok", "std_msgs/msg/String", [])
    w.write(ok, 10**9 + 1, serialize_message(String(data="fine")))
    w.close()
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "notes.txt").write_text("not a bag\n")
    (tmp_path / "garbage.mcap").write_bytes(b"GARBAGE!" * 10)
    (tmp_path / "cut.mcap").write_bytes((good / "good.mcap").read_bytes()[:30])
    badmeta = tmp_path / "badmeta"
    shutil.copytree(good, badmeta)
    (badmeta / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9\n")
    db = tmp_path / "broken.db3"
    db.write_bytes(b"SQLite format 3\x00" + b"\x10\x00\x01\x01" + b"\x00" * 200)
    return {"good": good, "weird": weird, "empty_dir": tmp_path / "empty_dir", "notes": tmp_path / "notes.txt",
            "garbage": tmp_path / "garbage.mcap", "cut": tmp_path / "cut.mcap", "badmeta": badmeta,
            "broken_db3": db, "missing": tmp_path / "no_such_bag"}


@pytest.mark.parametrize(("which", "problem"), [
    ("missing", "no such bag"),
    ("empty_dir", "not a bag"),
    ("notes", "not a bag"),
    ("garbage", "not an MCAP file"),
    ("cut", "truncated"),
    ("badmeta", "metadata.yaml is not valid YAML"),
    ("broken_db3", "database"),
])
@pytest.mark.parametrize("command", ["info", "play"])
def test_bad_bags(ros_domain: int, bags: dict[str, Path], which: str, problem: str, command: str) -> None:
    path = bags[which]
    assert_one_error_line(cli(ros_domain, command, str(path)), str(path), problem)


def test_unknown_message_type(ros_domain: int, bags: dict[str, Path]) -> None:
    info = cli(ros_domain, "info", str(bags["weird"]))
    assert info.returncode == 0 and "nonexistent_msgs/msg/Thing" in info.stdout
    line = assert_one_error_line(cli(ros_domain, "play", str(bags["weird"])), str(bags["weird"]), "/weird",
                                 "nonexistent_msgs/msg/Thing", "not installed")
    assert "--topics" in line
    played = cli(ros_domain, "play", str(bags["weird"]), "--topics", "/ok", "--delay", "0")
    assert played.returncode == 0, played.stderr


def test_bad_options(ros_domain: int, bags: dict[str, Path], tmp_path: Path) -> None:
    good = str(bags["good"])
    assert_one_error_line(cli(ros_domain, "play", good, "--topics", "/nope"), good, "/nope", "not in the bag")
    assert_one_error_line(cli(ros_domain, "play", good, "--start-offset", "99"), good, "beyond the end")
    assert_one_error_line(cli(ros_domain, "record", "-o", good, "/x"), good, "already exists")
    assert_one_error_line(cli(ros_domain, "record", "-o", str(tmp_path / "new")), "nothing to record")
    assert_one_error_line(cli(ros_domain, "record", "-o", str(tmp_path / "new"), "--all", "--exclude", "("),
                          "not a valid regular expression")
    assert not (tmp_path / "new").exists()
    assert_one_error_line(cli(ros_domain, "recover", good, "-o", good), "already exists")
    usage = cli(ros_domain, "play", good, "--rate", "0")
    assert usage.returncode == 2 and "must be > 0" in usage.stderr and "Traceback" not in usage.stderr
