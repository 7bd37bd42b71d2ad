"""``subgoal-bag analyse BAG [-o DIR] [--at TIME ...] [--scenario S]``: evaluate a recorded run offline.

From a bag of an experiment run (``subgoal-demo``'s ``<out>/bag``, or any bag with the run's
topics) this recomputes, with the live runner's own code (``subgoal_evaluation.summary``),
the moving distance, the timeline of discoveries, selections and task completions, and the
final object poses, and writes ``summary.json`` (the live run's fields; ``wall_time_s`` is null:
a bag on sim time does not know it) and ``trajectory.png`` into DIR (default: ``analysis/`` next
to a bag directory, ``<name>_analysis/`` next to a bare file, so the live run's files are never
overwritten). ``--at TIME`` adds
``snapshot_<t>.png``: field, objects, robot and the executive's current intermediate goal at
TIME, in sim seconds after the bag's start (``--at 42``) or on the bag's own clock
(``--at @42.5``, the ``t`` of the timeline).

The scenario (field, goals) comes from ``--scenario``, else from the runner's ``/demo/run``
message in the bag, else from the built-in scenario whose objects start where the bag's first
``/sim/objects`` has them.
"""
from __future__ import annotations

import argparse
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .errors import BagError

CLOCK_TOPIC = "/clock"
MATCH_TOLERANCE_M = 0.02  # a built-in scenario matches when every object starts this close


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The ``analyse`` subcommand's arguments."""
    p.add_argument("bag", type=Path, help="bag directory, .mcap or .db3 file of a run")
    p.add_argument("-o", "--output", type=Path, metavar="DIR",
                   help="where summary.json, trajectory.png and snapshots go (default: analysis/ next to the bag)")
    p.add_argument("--at", action="append", default=[], metavar="TIME",
                   help="also draw the field at TIME: sim seconds after the bag start, or @T on the bag's clock "
                        "(repeatable)")
    p.add_argument("--scenario", help="scenario name or YAML path (default: from the bag)")


def parse_at(text: str) -> tuple[float, bool]:
    """``"12.5"`` -> (12.5, relative); ``"@12.5"`` -> (12.5, absolute). BagError otherwise."""
    body = text.strip()
    absolute = body.startswith("@")
    body = body[1:] if absolute else body
    body = body[:-1] if body.endswith("s") else body
    try:
        value = float(body)
    except ValueError:
        raise BagError(f"--at {text!r}: not a time (seconds, e.g. 42 or @42.5)") from None
    if not math.isfinite(value) or (not absolute and value < 0):
        raise BagError(f"--at {text!r}: must be a finite time >= 0")
    return value, absolute


class _SimClock:
    """Bag stamps (ns) -> sim seconds: identity for bags stamped on /clock, else through the
    bag's recorded /clock messages (the last clock value received at or before the stamp)."""

    def __init__(self, sim_stamps: bool, pairs: Sequence[tuple[int, float]]) -> None:
        self.sim_stamps = sim_stamps or not pairs
        self._stamps = [p[0] for p in pairs]
        self._values = [p[1] for p in pairs]

    def __call__(self, stamp_ns: int) -> float:
        if self.sim_stamps:
            return stamp_ns * 1e-9
        import bisect

        k = bisect.bisect_right(self._stamps, stamp_ns)
        return self._values[max(k - 1, 0)]


def _deserializer(msgtype: str) -> Any:
    from rclpy.serialization import deserialize_message

    from .msgtypes import import_message_type

    cls = import_message_type(msgtype)
    return lambda data: deserialize_message(data, cls)


def read_run(reader: Any) -> tuple[Any, dict[str, Any] | None, _SimClock]:
    """The bag's RunRecords, the runner's /demo/run description (or None) and its clock mapping."""
    from subgoal_evaluation.messages import RUN_INFO_TOPIC, WATCHED, add_message
    from subgoal_evaluation.summary import RunRecords

    s = reader.summary
    names = {t.name for t in s.topics}
    if not names & {"/sim/robot_pose", "/robot_pose"}:
        raise BagError(f"{s.path}: not a bag of an experiment run (neither /sim/robot_pose nor /robot_pose in it)")
    sim_stamps = "/clock" in str(s.custom_data.get("timestamps", ""))
    pairs: list[tuple[int, float]] = []
    if not sim_stamps and CLOCK_TOPIC in names:
        decode = _deserializer(s.topic(CLOCK_TOPIC).msgtype)
        for m in reader.messages([CLOCK_TOPIC]):
            c = decode(m.data).clock
            pairs.append((m.timestamp, c.sec + 1e-9 * c.nanosec))
    clock = _SimClock(sim_stamps, pairs)
    by_topic = {w.topic: w for w in WATCHED if w.topic in names}
    decoders = {t.name: _deserializer(t.msgtype) for t in s.topics if t.name in by_topic or t.name == RUN_INFO_TOPIC}
    records = RunRecords()
    info: dict[str, Any] | None = None
    wanted = [*by_topic, *([RUN_INFO_TOPIC] if RUN_INFO_TOPIC in names else [])]
    for m in reader.messages(wanted):
        msg = decoders[m.topic](m.data)
        if m.topic == RUN_INFO_TOPIC:
            try:
                data = json.loads(msg.data)
            except ValueError:
                continue
            info = data if isinstance(data, dict) else info
            continue
        add_message(records, by_topic[m.topic].field, msg, clock(m.timestamp))
    return records.sorted(), info, clock


def resolve_scenario(arg: str | None, info: Mapping[str, Any] | None, records: Any) -> Any:
    """The run's Scenario: ``--scenario``, the bag's /demo/run, or the matching built-in."""
    from subgoal_common.scenario import ScenarioError, builtin_names, load_scenario, scenario_from_mapping

    if arg:
        try:
            scen = load_scenario(arg)
        except ScenarioError as exc:
            raise BagError(f"--scenario: {exc}") from None
        problem = _mismatch(scen, records)
        if problem:
            raise BagError(f"--scenario {arg}: not the scenario of this bag: {problem}")
        return scen
    if info and isinstance(info.get("scenario"), Mapping):
        try:
            return scenario_from_mapping(info["scenario"], source="/demo/run")
        except ScenarioError as exc:
            raise BagError(f"/demo/run in the bag: {exc}") from None
    if records.sim_objects:
        for name in builtin_names():
            scen = load_scenario(name)
            if not _mismatch(scen, records):
                return scen
    raise BagError("cannot tell which scenario the bag ran (no /demo/run, no matching built-in): give --scenario")


def _mismatch(scen: Any, records: Any) -> str | None:
    """Why the bag's first ground truth (/sim/objects) is not `scen`'s start, or None."""
    if not records.sim_objects:
        return None
    first = records.sim_objects[0].poses
    if set(first) != set(scen.object_ids):
        return f"objects {sorted(first)} in the bag, {sorted(scen.object_ids)} in scenario {scen.name}"
    for o in scen.objects:
        d = math.dist(o.start[:2], first[o.id][:2])
        if d > MATCH_TOLERANCE_M:
            return f"object {o.id} starts {d:.2f} m from where scenario {scen.name} puts it"
    return None


def run(ns: argparse.Namespace, _ros_args: list[str]) -> int:
    """The ``analyse`` command: returns 0; BagError for bad input."""
    from subgoal_evaluation.plotting import plot_snapshot, plot_trajectory
    from subgoal_evaluation.summary import build_summary, snapshot_at

    from .reader import BagReader

    ats = [parse_at(a) for a in ns.at]
    with BagReader(ns.bag) as reader:
        records, info, clock = read_run(reader)
        s = reader.summary
        bag_path = Path(s.path)
        start = clock(s.start_ns) if s.start_ns is not None else 0.0
        end = clock(s.end_ns) if s.end_ns is not None else start
        recovered = s.recovered
    scen = resolve_scenario(ns.scenario, info, records)
    times: list[float] = []
    for (value, absolute), text in zip(ats, ns.at, strict=True):
        t = value if absolute else start + value
        if not start - 1e-6 <= t <= end + 1e-6:
            raise BagError(f"--at {text}: outside the bag ({start:.2f} .. {end:.2f} s on its clock, "
                           f"{end - start:.2f} s long)")
        times.append(t)
    default = bag_path.parent / "analysis" if bag_path.is_dir() else bag_path.with_name(f"{bag_path.stem}_analysis")
    out = ns.output or default
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BagError(f"{out}: cannot create the output directory: {exc.strerror or exc}") from None
    summary = build_summary(records, scen, wall_time_s=None)
    summary["bag"] = str(bag_path)
    summary["analysed_from_bag"] = True
    if recovered:
        summary["bag_recovered"] = recovered
    if not clock.sim_stamps:
        summary["bag_timestamps"] = "system clock, mapped to sim time through /clock"
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    plot_trajectory(scen, records, summary, out / "trajectory.png")
    sizes = {o.id: o.size for o in scen.objects}
    written = [out / "summary.json", out / "trajectory.png"]
    for t in times:
        path = out / f"snapshot_{t:.1f}.png"
        plot_snapshot(scen, snapshot_at(records, t, sizes), path)
        written.append(path)
    verdict = "success" if summary["success"] else "not successful"
    print(f"{bag_path}: {scen.name}, {verdict}: {summary['reason']}")
    print(f"  moving distance {summary['moving_distance_m']} m, sim time {summary['sim_time_s']} s, "
          f"{len(summary['timeline'])} timeline entries")
    for path in written:
        print(f"  wrote {path}")
    return 0
