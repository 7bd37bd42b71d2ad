"""``subgoal-bag``: record, play, inspect and recover rosbag2 bags without rosbag2.

    subgoal-bag record -o DIR (TOPIC ... | --topics T ... | --all) [--exclude REGEX] [--max-cache-s S]
                       [--compress-images png|jpeg|none]
    subgoal-bag play BAG [--rate R] [--topics T ...] [--clock [HZ]] [--loop] [--start-offset S]
    subgoal-bag info BAG [--json]
    subgoal-bag recover BAG -o DIR
    subgoal-bag analyse BAG [-o DIR] [--at TIME ...] [--scenario S]

Each subcommand is a ``Command`` (arguments + run function) in ``COMMANDS``; a new one (e.g. an
analysis command) is one more entry. Bad input prints one ``subgoal-bag: error: ...`` line and
exits with 2; ``--ros-args ...`` is passed to rclpy (record and play).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from subgoal_common.cliargs import OneLineParser, non_negative_float, positive_float, positive_int

from .errors import BagError
from .images import ImageFormat
from .runtime import split_ros_args


@dataclass(frozen=True)
class Command:
    """One subcommand: its name, help line, argument setup and run function (-> exit code)."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace, list[str]], int]


_positive = positive_float  # finite numbers only: an infinite rate or cache would never finish
_non_negative = non_negative_float
_NODE_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_TOPIC_NAME = re.compile(r"/?[A-Za-z_~][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


def _node_name(text: str) -> str:
    """A ROS node name (letters, digits, '_', not starting with a digit): rclpy would raise later."""
    if not _NODE_NAME.fullmatch(text):
        raise argparse.ArgumentTypeError(f"not a valid ROS node name: {text!r} (letters, digits and '_', "
                                         "not starting with a digit)")
    return text


def _topic_name(text: str) -> str:
    """A ROS topic name: '/'-separated tokens of letters, digits and '_' (a token not starting with a digit)."""
    body = text.strip()
    if not _TOPIC_NAME.fullmatch(body) or "//" in body:
        raise argparse.ArgumentTypeError(f"not a valid ROS topic name: {text!r}")
    return body


# -- record ---------------------------------------------------------------------------------------


def _record_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("positional_topics", nargs="*", type=_topic_name, metavar="TOPIC", help="topics to record")
    p.add_argument("-o", "--output", type=Path, help="bag directory to create (default rosbag2_<date>)")
    p.add_argument("--topics", nargs="+", type=_topic_name, default=[], metavar="T", help="topics to record")
    p.add_argument("-a", "--all", action="store_true", help="record every topic (graph re-scanned)")
    p.add_argument("--exclude", metavar="REGEX", help="do not record topics matching REGEX (re.search)")
    p.add_argument("--include-hidden", action="store_true", help="with --all, also hidden topics (/_x)")
    p.add_argument("--max-cache-s", type=_positive, default=1.0, metavar="S",
                   help="longest a received message stays in memory before it is in the file; "
                        "bounds what a hard kill loses (default 1.0)")
    p.add_argument("--qos-depth", type=positive_int, default=100, metavar="N",
                   help="history depth of the recorder's subscriptions (default 100)")
    p.add_argument("--rescan-s", type=_positive, default=1.0, metavar="S",
                   help="graph re-scan period for new topics and publishers (default 1.0)")
    p.add_argument("--use-sim-time", action="store_true",
                   help="stamp messages with /clock time instead of system time")
    p.add_argument("--max-queue-mb", type=_positive, default=1024.0, metavar="MB",
                   help="drop (and count) messages beyond this much unwritten data (default 1024)")
    p.add_argument("--drain-s", type=_non_negative, default=5.0, metavar="S",
                   help="after Ctrl-C, take messages already delivered until none came for 0.3 s, at most "
                        "this long (default 5.0; a recorder that runs behind needs longer)")
    p.add_argument("--executor", choices=["events", "single"], default="events",
                   help="rclpy executor: events (rclpy.experimental.EventsExecutor, default) or single "
                        "(SingleThreadedExecutor)")
    p.add_argument("--node-name", type=_node_name, default="subgoal_bag_recorder", help="recorder node name")
    p.add_argument("--compress-images", choices=[f.value for f in ImageFormat], default="none",
                   help="store every sensor_msgs/Image topic T as T/compressed (sensor_msgs/CompressedImage): "
                        "png (lossless), jpeg (smaller, lossy) or none (as received, the default)")
    p.add_argument("--jpeg-quality", type=int, default=90, metavar="Q",
                   help="JPEG quality 1-100 for --compress-images jpeg (default 90)")
    p.add_argument("--no-tf", action="store_true",
                   help="do not write /tf and /tf_static derived from /odom and /robot_pose (record live ones)")


def _record_run(ns: argparse.Namespace, ros_args: list[str]) -> int:
    from .recorder import RecordOptions, TopicSelection, fully_qualified, record

    topics = tuple(fully_qualified(t) for t in [*ns.positional_topics, *ns.topics])
    if not topics and not ns.all:
        raise BagError("record: nothing to record: give topics, --topics T ... or --all")
    if ns.exclude is not None:
        try:
            re.compile(ns.exclude)
        except re.error as exc:
            raise BagError(f"record: --exclude {ns.exclude!r} is not a valid regular expression: {exc}"
                           ) from None
    if ns.qos_depth < 1:
        raise BagError(f"record: --qos-depth must be >= 1, got {ns.qos_depth}")
    if not 1 <= ns.jpeg_quality <= 100:
        raise BagError(f"record: --jpeg-quality must be in 1..100, got {ns.jpeg_quality}")
    output = ns.output or Path(datetime.now(UTC).astimezone().strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
    return record(RecordOptions(
        output=output,
        selection=TopicSelection(topics, ns.all, ns.exclude, ns.include_hidden),
        max_cache_s=ns.max_cache_s,
        qos_depth=ns.qos_depth,
        rescan_s=ns.rescan_s,
        use_sim_time=ns.use_sim_time,
        max_queue_mb=ns.max_queue_mb,
        drain_s=ns.drain_s,
        node_name=ns.node_name,
        ros_args=tuple(ros_args),
        executor=ns.executor,
        compress_images=ImageFormat(ns.compress_images),
        jpeg_quality=ns.jpeg_quality,
        tf=not ns.no_tf,
    ))


# -- play -----------------------------------------------------------------------------------------


def _play_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag directory, .mcap or .db3 file")
    p.add_argument("-r", "--rate", type=_positive, default=1.0, help="playback rate (default 1.0)")
    p.add_argument("--topics", nargs="+", type=_topic_name, metavar="T", help="play only these topics")
    p.add_argument("--clock", nargs="?", type=_positive, const=40.0, default=None, metavar="HZ",
                   help="publish /clock from the bag time at HZ (default 40)")
    p.add_argument("-l", "--loop", action="store_true", help="play again and again")
    p.add_argument("--start-offset", type=_non_negative, default=0.0, metavar="S",
                   help="start S seconds after the first message")
    p.add_argument("--delay", type=_non_negative, default=1.0, metavar="S",
                   help="wait S seconds after creating publishers, for discovery (default 1.0)")
    p.add_argument("--wait-for-subscribers", nargs="?", type=_non_negative, const=30.0, default=None,
                   metavar="S", help="before playing, wait (at most S s, default 30) until every played "
                                     "topic has a subscriber")
    p.add_argument("--node-name", type=_node_name, default="subgoal_bag_player", help="player node name")


def _play_run(ns: argparse.Namespace, ros_args: list[str]) -> int:
    from .player import PlayOptions, play

    return play(PlayOptions(
        bag=ns.bag,
        rate=ns.rate,
        topics=tuple(ns.topics) if ns.topics else None,
        clock_hz=ns.clock,
        loop=ns.loop,
        start_offset_s=ns.start_offset,
        delay_s=ns.delay,
        wait_for_subscribers_s=ns.wait_for_subscribers,
        node_name=ns.node_name,
        ros_args=tuple(ros_args),
    ))


# -- info -----------------------------------------------------------------------------------------


def _info_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag directory, .mcap or .db3 file")
    p.add_argument("--json", action="store_true", help="machine-readable output")


def _stamp(ns: int | None) -> str:
    if ns is None:
        return "-"
    when = datetime.fromtimestamp(ns / 1e9, UTC)
    human = when.strftime("%Y-%m-%d %H:%M:%S.%f UTC") if ns > 10**17 else "sim time"
    return f"{ns / 1e9:.9f} ({human})"


def info_dict(summary: Any) -> dict[str, Any]:
    """``BagSummary`` as plain data (what ``info --json`` prints)."""
    from .qos import qos_to_dicts

    return {
        "path": str(summary.path),
        "storage": summary.storage,
        "files": [str(f) for f in summary.files],
        "recovered": summary.recovered,
        "message_count": summary.message_count,
        "start_ns": summary.start_ns,
        "end_ns": summary.end_ns,
        "duration_s": summary.duration_s,
        "topics": [
            {"name": t.name, "type": t.msgtype, "count": t.count, "offered_qos_profiles": qos_to_dicts(t.qos)}
            for t in summary.topics
        ],
        "custom_data": summary.custom_data,
    }


def _info_run(ns: argparse.Namespace, _ros_args: list[str]) -> int:
    from .qos import describe
    from .reader import BagReader

    with BagReader(ns.bag) as reader:
        s = reader.summary
    if ns.json:
        print(json.dumps(info_dict(s), indent=2))
        return 0
    size = sum(f.stat().st_size for f in s.files if f.exists())
    lines = [
        f"Bag:        {s.path}",
        f"Storage:    {s.storage}, {len(s.files)} file(s), {size / 2**20:.1f} MiB",
    ]
    if s.recovered:
        lines.append(f"Recovered:  {s.recovered}")
    lines += [
        f"Start:      {_stamp(s.start_ns)}",
        f"End:        {_stamp(s.end_ns)}",
        f"Duration:   {s.duration_s:.3f} s",
        f"Messages:   {s.message_count}",
        f"Topics:     {len(s.topics)}",
    ]
    width = max((len(t.name) for t in s.topics), default=0)
    twidth = max((len(t.msgtype) for t in s.topics), default=0)
    for t in s.topics:
        lines.append(f"  {t.name:<{width}}  {t.msgtype:<{twidth}}  {t.count:>8}  {describe(t.qos)}")
    for key, value in sorted(s.custom_data.items()):
        lines.append(f"  custom_data {key}: {value}")
    print("\n".join(lines))
    return 0


# -- recover --------------------------------------------------------------------------------------


def _recover_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", type=Path, help="bag (e.g. a recording that was killed)")
    p.add_argument("-o", "--output", type=Path, required=True, help="new bag directory to write")


def _recover_run(ns: argparse.Namespace, _ros_args: list[str]) -> int:
    from .reader import BagReader
    from .writer import BagWriter

    with BagReader(ns.bag) as reader:
        s = reader.summary
        writer = BagWriter(ns.output, custom_data={**s.custom_data, "recovered_from": str(s.path)})
        try:
            conns = {(t.name, t.msgtype): writer.add_topic(t.name, t.msgtype, t.qos) for t in s.topics}
            count = 0
            for msg in reader.messages():
                writer.write(conns[(msg.topic, msg.msgtype)], msg.timestamp, msg.data)
                count += 1
        except BaseException:
            writer.abort()
            raise
        writer.close()
    note = f" ({s.recovered})" if s.recovered else ""
    print(f"wrote {ns.output}: {count} messages on {len(s.topics)} topics{note}")
    return 0


# -- analyse --------------------------------------------------------------------------------------


def _analyse_args(p: argparse.ArgumentParser) -> None:
    from .analyse import add_arguments

    add_arguments(p)


def _analyse_run(ns: argparse.Namespace, ros_args: list[str]) -> int:
    from .analyse import run

    return run(ns, ros_args)


def _check_tf_args(p: argparse.ArgumentParser) -> None:
    from .tfcheck import add_arguments

    add_arguments(p)


def _check_tf_run(ns: argparse.Namespace, ros_args: list[str]) -> int:
    from .tfcheck import run

    return run(ns)


COMMANDS: tuple[Command, ...] = (
    Command("record", "record topics into a rosbag2 (MCAP) bag", _record_args, _record_run),
    Command("play", "publish a bag's messages with their original timing", _play_args, _play_run),
    Command("info", "topics, types, counts and duration of a bag", _info_args, _info_run),
    Command("recover", "rewrite a bag (e.g. a killed recording) as a complete bag", _recover_args,
            _recover_run),
    Command("analyse", "recompute a run's summary.json, trajectory.png and --at snapshots from its bag",
            _analyse_args, _analyse_run),
    Command("check-tf", "map->base_link from /tf against the ground truth /sim/robot_pose (p95 error)",
            _check_tf_args, _check_tf_run),
)


def build_parser() -> argparse.ArgumentParser:
    """The ``subgoal-bag`` argument parser."""
    parser = OneLineParser(
        prog="subgoal-bag", description="Record, play and inspect rosbag2 bags (MCAP, SQLite3).",
        epilog="ROS arguments (remaps, parameters) go after --ros-args.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for cmd in COMMANDS:
        p = sub.add_parser(cmd.name, help=cmd.help, description=cmd.help)
        cmd.add_arguments(p)
        p.set_defaults(run=cmd.run)
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Run ``subgoal-bag``; returns the exit code (2 for bad input, with one error line)."""
    argv = list(sys.argv[1:] if args is None else args)
    ours, ros_args = split_ros_args(argv)
    try:
        ns = build_parser().parse_args(ours)
    except SystemExit as exc:  # --help (0) or a usage error (2)
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    try:
        return int(ns.run(ns, ros_args))
    except BagError as exc:
        print(f"subgoal-bag: error: {' '.join(str(exc).split())}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `subgoal-bag info x | head`
        return 0


if __name__ == "__main__":
    sys.exit(main())
