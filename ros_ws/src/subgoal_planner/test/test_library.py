"""The subgoal library: determinism across workers, storage checks, nearest-state selection."""
from __future__ import annotations

import io
import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from subgoal_common.scenario import load_scenario
from subgoal_common.world import World, same_configs
from subgoal_planner.core.library import (
    Library,
    LibraryError,
    build_library,
    fresh_initial_states,
    goal_sets,
    load_library,
    run_from_library,
)

ROOT = Path(__file__).resolve().parents[4]
CLI = ROOT / ".venv" / "bin" / "subgoal-library"


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Library, Path]:
    scen = load_scenario("field3")
    lib = build_library(scen, initial_states=3, seed=5, workers=1)
    path = tmp_path_factory.mktemp("lib") / "small.npz"
    lib.save(path)
    return lib, path


def test_goal_sets_are_every_subset_of_two_or_more() -> None:
    scen = load_scenario("field3")
    assert goal_sets(scen) == [("A", "B"), ("A", "C"), ("B", "C"), ("A", "B", "C")]


def test_same_seed_same_data_whatever_the_number_of_workers(small: tuple[Library, Path], tmp_path: Path) -> None:
    lib1, path1 = small
    lib2 = build_library(load_scenario("field3"), initial_states=3, seed=5, workers=2, chunk=2)
    path2 = tmp_path / "two.npz"
    lib2.save(path2)
    assert lib1.header["data_sha256"] == lib2.header["data_sha256"]
    a, b = load_library(path1), load_library(path2)
    for key in a.sets:
        np.testing.assert_array_equal(a.sets[key].states, b.sets[key].states)
        np.testing.assert_array_equal(a.sets[key].offsets, b.sets[key].offsets)
    lib3 = build_library(load_scenario("field3"), initial_states=3, seed=6, workers=1)
    assert lib3.header["data_sha256"] != lib1.header["data_sha256"]


def test_header_counts_and_round_trip(small: tuple[Library, Path]) -> None:
    lib, path = small
    loaded = load_library(path, load_scenario("field3"))
    h = loaded.header
    assert h["schema"] == 2 and h["scenario"] == "field3" and h["series"] == 12 and h["failed"] == 0
    assert [s["series"] for s in h["sets"]] == [3, 3, 3, 3]
    for key, gs in lib.sets.items():
        np.testing.assert_allclose(loaded.sets[key].states, gs.states, atol=1e-6)  # stored as float32


def test_failed_runs_are_counted_not_dropped(tmp_path: Path) -> None:
    lib = build_library(load_scenario("field3"), initial_states=2, seed=1, workers=1, max_steps=1)
    assert lib.header["series"] == 8
    assert lib.header["failed"] == sum(s["failed"] for s in lib.header["sets"]) > 0
    for gs in lib.sets.values():
        assert gs.n_series == 2
        assert (np.diff(gs.offsets)[~gs.ok] == 0).all()


def _rewrite(src: Path, dst: Path, header_edit: dict[str, object]) -> None:
    with np.load(src, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    header = json.loads(arrays["header"].tobytes())
    header.update(header_edit)
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    dst.write_bytes(buf.getvalue())


@pytest.mark.slow
def test_bad_files_are_rejected_with_a_clear_message(small: tuple[Library, Path], tmp_path: Path) -> None:
    _, path = small
    raw = path.read_bytes()
    cases = {}
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    cases["trunc.npz"] = "corrupt or truncated"
    flipped = bytearray(raw)
    mid = len(raw) // 2
    flipped[mid : mid + 64] = bytes(64)
    (tmp_path / "flip.npz").write_bytes(bytes(flipped))
    cases["flip.npz"] = "corrupt"
    _rewrite(path, tmp_path / "v1.npz", {"schema": 1})
    cases["v1.npz"] = "library schema 1"
    (tmp_path / "text.npz").write_text("not a library", encoding="utf-8")
    cases["text.npz"] = "corrupt or truncated"
    buf = io.BytesIO()
    np.savez(buf, x=np.zeros(3))
    (tmp_path / "other.npz").write_bytes(buf.getvalue())
    cases["other.npz"] = "not a subgoal library"
    for name, words in cases.items():
        with pytest.raises(LibraryError, match=words) as info:
            load_library(tmp_path / name)
        assert str(info.value).startswith(str(tmp_path / name))
        proc = subprocess.run([str(CLI), "info", str(tmp_path / name)], capture_output=True, text=True, check=False)
        assert proc.returncode == 2, (name, proc.stdout, proc.stderr)
        assert len(proc.stderr.strip().splitlines()) == 1 and words in proc.stderr and "Traceback" not in proc.stderr
    with pytest.raises(LibraryError, match="built for scenario 'field3'"):
        load_library(path, load_scenario("paper3"))
    with pytest.raises(LibraryError, match="no such library file"):
        load_library(tmp_path / "missing.npz")


def metric(a: np.ndarray, b: np.ndarray, rho: float) -> float:
    """The documented selection metric, written out independently of the k-d tree embedding."""
    d = a - b
    ang = (d[:, 2] + math.pi) % (2 * math.pi) - math.pi
    return float(np.sqrt((d[:, 0] ** 2 + d[:, 1] ** 2 + (2 * rho * np.sin(ang / 2)) ** 2).sum()))


def test_selection_matches_brute_force_on_random_off_grid_queries(small: tuple[Library, Path]) -> None:
    lib, _ = small
    rng = np.random.default_rng(0)
    for gs in lib.sets.values():
        ids = list(gs.ids)
        for _ in range(40):
            q = np.column_stack([rng.uniform(0, 2.7, len(ids)), rng.uniform(0, 3.5, len(ids)),
                                 rng.uniform(-4, 4, len(ids))])
            sel = lib.select(ids, q)
            brute = [metric(q, g, gs.rho) for g in gs.states]
            best = int(np.argmin(brute))
            assert sel.distance == pytest.approx(brute[best], abs=1e-9)
            row = int(gs.offsets[sel.series_id]) + sel.index
            assert brute[row] == pytest.approx(brute[best], abs=1e-9)
            assert same_configs(sel.remaining[-1], gs.states[int(gs.offsets[sel.series_id + 1]) - 1]).all()
        # the recognized set may be given in any order
        perm = ids[::-1]
        q = np.column_stack([rng.uniform(0, 2.7, len(ids)), rng.uniform(0, 3.5, len(ids)), np.zeros(len(ids))])
        assert lib.select(perm, q[::-1]).distance == pytest.approx(lib.select(ids, q).distance)
    with pytest.raises(LibraryError, match="no goal set"):
        lib.select(["A"], np.zeros((1, 3)))


def test_adaptation_from_fresh_off_grid_states_reaches_the_goal(small: tuple[Library, Path]) -> None:
    lib, _ = small
    scen = load_scenario("field3")
    world = World.from_scenario(scen)
    rng = np.random.default_rng(0)
    for state, robot in fresh_initial_states(world, scen, lib, seed=3, count=3):
        # perceived poses are never on the grid: up to 1 cm and 1.7 degrees off
        state = state + np.column_stack([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.01, 0.01, 3),
                                         rng.uniform(-0.03, 0.03, 3)])
        assert not any((np.abs(state - g) < 1e-9).all() for g in lib.sets["A+B+C"].initial)
        for planned in (True, False):
            sel, ex = run_from_library(world, lib, state, robot, np.random.default_rng(2), planned, max_steps=5000)
            assert ex.status.value == "reached", planned
            assert same_configs(ex.state, scen.goal_state()).all()
            assert sel.goal_set == ("A", "B", "C")


def test_query_cli(small: tuple[Library, Path]) -> None:
    _, path = small
    proc = subprocess.run([str(CLI), "query", "--library", str(path), "--objects", "A=0.5,1.6,1.57;C=1.4,2.3,0"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("goal set A+C: series ") and "selected" in proc.stdout and "goal" in proc.stdout
    bad = subprocess.run([str(CLI), "query", "--library", str(path), "--objects", "A=0.5,nan,0"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "three finite numbers" in bad.stderr


def test_libraries_from_planned_random_and_both_sources_count_their_series_and_failures(tmp_path: Path) -> None:
    """Issue 16 item 4: `--series-source planned|random|both`; per goal set the series of each source
    and the failed runs are counted, the source of every series is stored, same seed same library."""
    from subgoal_planner.core.library import SOURCE_CODES

    scen = load_scenario("swap2")
    both = build_library(scen, 3, seed=5, workers=1, series_source="both")
    info = both.header["sets"][0]
    assert both.header["series_source"] == "both"
    assert (info["series_random"], info["series_planned"], info["failed_planned"]) == (3, 3, 0)
    gs = both.sets["A+B"]
    assert gs.n_series == 6 and gs.source is not None
    assert sorted(gs.source.tolist()) == [SOURCE_CODES["random"]] * 3 + [SOURCE_CODES["planned"]] * 3
    for s in range(gs.n_series):
        series = gs.series(s)
        assert same_configs(series.states[-1], scen.goal_state()).all()
    # a planned series pairs with a random one from the same initial state
    assert np.array_equal(gs.initial[0], gs.initial[1])
    # the random half is the random-only library's (the planner draws no random numbers)
    rand = build_library(scen, 3, seed=5, workers=1)
    assert np.array_equal(rand.sets["A+B"].states, np.concatenate([gs.series(s).states for s in (1, 3, 5)]))
    planned = build_library(scen, 3, seed=5, workers=2, series_source="planned", chunk=1)
    p = planned.sets["A+B"]
    assert p.source is not None and (p.source == SOURCE_CODES["planned"]).all()
    assert np.array_equal(p.initial, gs.initial[0::2])
    assert np.array_equal(p.states, np.concatenate([gs.series(s).states for s in (0, 2, 4)]))
    path = tmp_path / "lib.npz"
    planned.save(path)
    back = load_library(path, scen)
    assert back.sets["A+B"].source is not None and np.array_equal(back.sets["A+B"].source, p.source)
    # a planner that cannot finish: every planned run counted as failed, none selected
    starved = build_library(scen, 2, seed=5, workers=1, series_source="planned", plan_evaluations=1)
    s0 = starved.header["sets"][0]
    assert (s0["series_planned"], s0["failed_planned"], starved.header["failed"]) == (0, 2, 2)
