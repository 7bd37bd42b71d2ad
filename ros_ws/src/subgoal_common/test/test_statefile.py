"""A node's restart state on disk: written atomically, read back, anything unusable refused with one line."""
from __future__ import annotations

from pathlib import Path

import pytest
from subgoal_common.statefile import StateError, finite_floats, read_state, write_state


def test_a_state_written_is_read_back_and_no_temporary_file_stays(tmp_path: Path) -> None:
    path = tmp_path / "state" / "driver.json"
    assert read_state(path, "driver") is None  # no file: a first start
    write_state(path, "driver", {"map_odom": [0.1, 0.2, 0.3], "carried": "A"})
    write_state(path, "driver", {"map_odom": [0.4, 0.5, 0.6], "carried": None})
    assert read_state(path, "driver") == {"map_odom": [0.4, 0.5, 0.6], "carried": None}
    assert [p.name for p in path.parent.iterdir()] == ["driver.json"]


def test_a_state_that_cannot_be_written_leaves_the_old_one(tmp_path: Path) -> None:
    path = tmp_path / "explorer.json"
    write_state(path, "explorer", {"covered": [1, 2]})
    with pytest.raises(ValueError):
        write_state(path, "explorer", {"covered": [float("nan")]})  # not JSON: refused before the rename
    assert read_state(path, "explorer") == {"covered": [1, 2]}
    assert [p.name for p in tmp_path.iterdir()] == ["explorer.json"]


@pytest.mark.parametrize(("text", "why"), [
    ("{not json", "not a JSON state file"),
    ('{"schema": 1, "kind": "driver", "state": {"x": NaN}}', "not a JSON state file"),
    ('{"schema": 2, "kind": "driver", "state": {}}', "not a schema-1 state file"),
    ('[1, 2]', "not a schema-1 state file"),
    ('{"schema": 1, "kind": "perception", "state": {}}', "the state of 'perception', not of 'driver'"),
])
def test_an_unusable_file_is_refused_with_one_line_naming_it(tmp_path: Path, text: str, why: str) -> None:
    path = tmp_path / "driver.json"
    path.write_text(text)
    with pytest.raises(StateError) as err:
        read_state(path, "driver")
    assert str(err.value).startswith(str(path)) and why in str(err.value) and "\n" not in str(err.value)


def test_finite_floats_refuses_what_is_not_n_finite_numbers() -> None:
    assert finite_floats([1, 2.5, -3], 3, "pose") == (1.0, 2.5, -3.0)
    for bad in ([1, 2], [1, True, 3], [1, 2, float("inf")], "abc", None):
        with pytest.raises(StateError, match="pose"):
            finite_floats(bad, 3, "pose")
