"""Scenario schema v1: built-ins load, every kind of bad input gives one clear line and exit code 2."""
from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from subgoal_common.scenario import ScenarioError, builtin_names, load_scenario, parse_scenario
from subgoal_common.world import World

# what users run after `make setup`
EXPERIMENT = Path(__file__).resolve().parents[4] / ".venv" / "bin" / "subgoal-experiment"

GOOD = """
name: t
field: {width: 3.0, height: 2.0}
cell: 0.05
robot: {radius: 0.2}
obstacles:
  - {x: 1.4, y: 1.25, width: 1.6, height: 0.1}
objects:
  - {id: A, size: [0.4, 0.3], start: [0.75, 0.5, 0.0], goal: [2.5, 1.675, 0.0], holding: [-0.45, 0.0, 0.0]}
  - {id: B, size: [0.4, 0.3], start: [2.0, 0.5, 0.0], goal: [1.9, 1.675, 0.0], holding: [-0.45, 0.0, 0.0]}
"""


def test_builtins_load_and_validate() -> None:
    assert {"paper3", "field3"} <= set(builtin_names())
    for name in ("paper3", "field3"):
        scen = load_scenario(name)
        World.from_scenario(scen)  # holding poses reachable at the planner's clearance
        assert scen.object_ids == ("A", "B", "C")
    field3 = load_scenario("field3")
    assert (field3.width, field3.height) == (2.7, 3.5)


def test_good_scenario_round_trips_and_hash_is_content_based() -> None:
    a = parse_scenario(GOOD, "a.yaml")
    b = parse_scenario("# a comment\n" + GOOD, "b.yaml")
    assert a == b and a.content_hash() == b.content_hash()
    assert parse_scenario(__import__("yaml").safe_dump(a.to_dict()), "c.yaml") == a
    # default robot start: free, near the lower-left corner
    assert a.robot_start[0] < 0.5 and a.robot_start[1] < 0.5


@pytest.mark.parametrize(
    ("old", "new", "field", "words"),
    [
        ("name: t", "nme: t", "nme", "unknown key"),
        ("cell: 0.05\n", "", "cell", "missing required key"),
        ("cell: 0.05", "cell: -1", "cell", "must be > 0"),
        ("cell: 0.05", "cell: .nan", "cell", "finite number"),
        ("size: [0.4, 0.3], start: [0.75", "size: [0.4], start: [0.75", "objects[0].size", "list of 2"),
        ("start: [0.75, 0.5, 0.0]", "start: [2.9, 0.5, 0.0]", "objects[0].start", "outside the field"),
        ("start: [2.0, 0.5, 0.0]", "start: [0.9, 0.5, 0.0]", "objects[1].start", "overlaps object A at start"),
        ("goal: [1.9, 1.675, 0.0]", "goal: [2.3, 1.675, 0.0]", "objects[1].goal", "overlaps object A at goal"),
        ("goal: [2.5, 1.675, 0.0]", "goal: [2.5, 1.3, 0.0]", "objects[0].goal", "static obstacle"),
        ("holding: [-0.45, 0.0, 0.0]}\n  - {id: B", "holding: [-0.1, 0.0, 0.0]}\n  - {id: B",
         "objects[0].holding", "overlaps object A itself"),
        ("id: B", "id: A", "objects[1].id", "duplicate"),
        ("robot: {radius: 0.2}", "robot: {radius: 0.2, start: [1.5, 1.3, 0]}", "robot.start", "static obstacle"),
    ],
)
def test_bad_field_is_named_with_its_value(old: str, new: str, field: str, words: str) -> None:
    assert old in GOOD
    with pytest.raises(ScenarioError) as info:
        parse_scenario(GOOD.replace(old, new, 1), "bad.yaml")
    msg = str(info.value)
    assert msg.startswith(f"bad.yaml: {field} = ")
    assert words in msg
    assert "\n" not in msg


def test_holding_pose_never_reachable_is_caught_by_the_planner_check() -> None:
    # turned around at its goal, A's holding pose is 0.21 m from the right wall: the disk
    # (r = 0.2) fits, the planner's clearance does not
    text = GOOD.replace("goal: [2.5, 1.675, 0.0]", "goal: [2.34, 1.675, 3.14159265]")
    scen = parse_scenario(text, "tight.yaml")
    with pytest.raises(ScenarioError, match=r"tight.yaml: objects\[0\]\.holding = .*not reachable"):
        World.from_scenario(scen)


def test_unknown_name_and_missing_file() -> None:
    with pytest.raises(ScenarioError, match="no built-in scenario"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario("/nonexistent/x.yaml")


def test_cli_reports_bad_scenario_in_one_line_with_exit_code_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(GOOD.replace("cell: 0.05", "cell: zero"), encoding="utf-8")
    proc = subprocess.run([str(EXPERIMENT), "--scenario", str(bad), "--trials", "1"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.yaml: cell = 'zero': must be a finite number" in lines[0]
    assert "Traceback" not in proc.stderr
    yaml_err = tmp_path / "y.yaml"
    yaml_err.write_text("name: [unclosed\n", encoding="utf-8")
    proc = subprocess.run([str(EXPERIMENT), "--scenario", str(yaml_err)], capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and "not valid YAML" in proc.stderr and "Traceback" not in proc.stderr
