"""QoS profiles between rclpy, rosbags and rosbag2 metadata, and the recorder's / player's QoS choices.

rosbag2 on Jazzy writes metadata version 9: in ``metadata.yaml`` each topic's ``offered_qos_profiles``
is a YAML *sequence* of mappings with policy *names* (``keep_last``, ``best_effort``,
``transient_local``, ``automatic``...); in an MCAP file the channel's ``offered_qos_profiles``
user-data entry is the same sequence dumped to a YAML *string*. Durations are ``{sec, nsec}``;
"infinite" is ``RMW_DURATION_INFINITE`` = 9223372036 s 854775807 ns. Older bags (version <= 8)
store the policies as integers; Foxy-era bags store other "infinite" values. Both are read here.

One ``Qos`` (rosbags' named tuple) per publisher that was on the topic when it was subscribed,
like ``ros2 bag record``. rmw does not report a remote publisher's history and depth, so these
come out as ``unknown`` / 0, as in bags recorded by rosbag2.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import yaml
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

INFINITE_NS = 2**63 - 1
"""RMW_DURATION_INFINITE in nanoseconds (9223372036 s + 854775807 ns)."""

# "Infinite" as written by Foxy-era rmw implementations (rosbag2_storage/qos.cpp translates them too).
_FOXY_INFINITE: frozenset[tuple[int, int]] = frozenset(
    {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF), divmod(0x7FFFFFFFFFFFFFFF, 10**9)}
)

DEFAULT_PLAYBACK_DEPTH = 10
"""History depth the player uses when the bag does not know the publisher's depth (as rosbag2)."""


def _time_from_ns(ns: int) -> QosTime:
    ns = min(max(int(ns), 0), INFINITE_NS)
    sec, nsec = divmod(ns, 10**9)
    return QosTime(sec, nsec)


def _time_to_ns(t: QosTime) -> int:
    if (t.sec, t.nsec) in _FOXY_INFINITE:
        return INFINITE_NS
    return min(t.sec * 10**9 + t.nsec, INFINITE_NS)


def _normalize_time(t: QosTime) -> QosTime:
    return _time_from_ns(_time_to_ns(t))


def qos_from_rclpy(profile: Any) -> Qos:
    """An rclpy ``QoSProfile`` (e.g. ``TopicEndpointInfo.qos_profile``) as a rosbags ``Qos``."""
    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        _time_from_ns(profile.deadline.nanoseconds),
        _time_from_ns(profile.lifespan.nanoseconds),
        QosLiveliness(int(profile.liveliness)),
        _time_from_ns(profile.liveliness_lease_duration.nanoseconds),
        bool(profile.avoid_ros_namespace_conventions),
    )


def qos_to_rclpy(qos: Qos, *, default_depth: int = DEFAULT_PLAYBACK_DEPTH) -> Any:
    """A valid rclpy ``QoSProfile`` for creating an endpoint from a recorded ``Qos``.

    Policies an endpoint cannot use (``unknown``, ``best_available``, history without a depth) are
    replaced by the ROS defaults: keep_last(``default_depth``), reliable, volatile, automatic.
    """
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )

    if qos.history == QosHistory.KEEP_ALL:
        history, depth = HistoryPolicy.KEEP_ALL, max(qos.depth, 1)
    elif qos.history == QosHistory.KEEP_LAST and qos.depth > 0:
        history, depth = HistoryPolicy.KEEP_LAST, qos.depth
    else:
        history, depth = HistoryPolicy.KEEP_LAST, default_depth
    reliability = {
        QosReliability.SYSTEM_DEFAULT: ReliabilityPolicy.SYSTEM_DEFAULT,
        QosReliability.RELIABLE: ReliabilityPolicy.RELIABLE,
        QosReliability.BEST_EFFORT: ReliabilityPolicy.BEST_EFFORT,
    }.get(qos.reliability, ReliabilityPolicy.RELIABLE)
    durability = {
        QosDurability.SYSTEM_DEFAULT: DurabilityPolicy.SYSTEM_DEFAULT,
        QosDurability.TRANSIENT_LOCAL: DurabilityPolicy.TRANSIENT_LOCAL,
        QosDurability.VOLATILE: DurabilityPolicy.VOLATILE,
    }.get(qos.durability, DurabilityPolicy.VOLATILE)
    liveliness = {
        QosLiveliness.SYSTEM_DEFAULT: LivelinessPolicy.SYSTEM_DEFAULT,
        QosLiveliness.MANUAL_BY_TOPIC: LivelinessPolicy.MANUAL_BY_TOPIC,
    }.get(qos.liveliness, LivelinessPolicy.AUTOMATIC)

    def duration(t: QosTime) -> Any:
        return Duration(nanoseconds=_time_to_ns(t))

    return QoSProfile(
        history=history,
        depth=depth,
        reliability=reliability,
        durability=durability,
        deadline=duration(qos.deadline),
        lifespan=duration(qos.lifespan),
        liveliness=liveliness,
        liveliness_lease_duration=duration(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def qos_to_dicts(profiles: Iterable[Qos]) -> list[dict[str, Any]]:
    """The version-9 ``offered_qos_profiles`` sequence of ``metadata.yaml`` (policy names)."""
    return [dict(d) for d in dump_qos_v9(list(profiles))]


def qos_to_yaml(profiles: Iterable[Qos]) -> str:
    """The version-9 ``offered_qos_profiles`` string of an MCAP channel ('' for no profiles)."""
    dicts = qos_to_dicts(profiles)
    if not dicts:
        return ""
    return str(yaml.safe_dump(dicts, default_flow_style=False, sort_keys=False)).strip()


def qos_from_yaml(serialized: str | Sequence[Mapping[str, Any]] | None) -> list[Qos]:
    """Parse ``offered_qos_profiles`` of any metadata version: YAML string or sequence, ints or names.

    Raises ``ValueError`` on malformed input.
    """
    if not serialized:
        return []
    try:
        profiles = parse_qos(serialized)  # type: ignore[arg-type]
    except (KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"malformed offered_qos_profiles: {exc!r}") from None
    except Exception as exc:  # rosbags raises ReaderError for bad YAML
        raise ValueError(f"malformed offered_qos_profiles: {exc}") from None
    return [
        q._replace(
            deadline=_normalize_time(q.deadline),
            lifespan=_normalize_time(q.lifespan),
            liveliness_lease_duration=_normalize_time(q.liveliness_lease_duration),
        )
        for q in profiles
    ]


def describe(profiles: Sequence[Qos]) -> str:
    """Short human form, e.g. ``best_effort/volatile`` or ``reliable/transient_local x2``."""
    if not profiles:
        return "-"
    kinds = sorted({f"{q.reliability.name.lower()}/{q.durability.name.lower()}" for q in profiles})
    text = ",".join(kinds)
    return text if len(profiles) == 1 else f"{text} x{len(profiles)}"


def subscription_qos(offers: Sequence[Qos], depth: int) -> Any:
    """The recorder's request, compatible with every offer (rosbag2's ``adapt_request_to_offers``).

    Reliable only if all publishers are reliable, transient local only if all are (so latched
    messages are received), keep_last(``depth``); deadline, lifespan and liveliness unspecified.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = bool(offers) and all(q.reliability == QosReliability.RELIABLE for q in offers)
    latched = bool(offers) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def is_weaker_request(new: Any, old: Any) -> bool:
    """True if request ``new`` drops reliability or durability that ``old`` asked for."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    return bool(
        (old.reliability == ReliabilityPolicy.RELIABLE and new.reliability != ReliabilityPolicy.RELIABLE)
        or (
            old.durability == DurabilityPolicy.TRANSIENT_LOCAL
            and new.durability != DurabilityPolicy.TRANSIENT_LOCAL
        )
    )


def playback_qos(recorded: Sequence[Qos]) -> Any:
    """The player's offer for a topic, from the profiles the original publishers offered.

    One profile (or several that agree): that profile, history defaulting to keep_last(10) when
    the bag does not know it. Mixed offers: the most compatible offer, reliable if any publisher
    was reliable and transient local if any was (rosbag2 falls back to its default instead, which
    would drop latching). No profiles (old bags): reliable, volatile, keep_last(10).
    """
    if not recorded:
        return qos_to_rclpy(_DEFAULT_QOS)
    first = recorded[0]
    reliable = any(q.reliability == QosReliability.RELIABLE for q in recorded)
    latched = any(q.durability == QosDurability.TRANSIENT_LOCAL for q in recorded)
    merged = first._replace(
        reliability=QosReliability.RELIABLE if reliable else first.reliability,
        durability=QosDurability.TRANSIENT_LOCAL if latched else first.durability,
    )
    if len(recorded) > 1:
        depths = [q.depth for q in recorded if q.history == QosHistory.KEEP_LAST and q.depth > 0]
        merged = merged._replace(
            history=QosHistory.KEEP_LAST if depths else QosHistory.UNKNOWN,
            depth=max(depths) if depths else 0,
        )
    return qos_to_rclpy(merged)


_DEFAULT_QOS = Qos(
    QosHistory.KEEP_LAST,
    DEFAULT_PLAYBACK_DEPTH,
    QosReliability.RELIABLE,
    QosDurability.VOLATILE,
    QosTime(0, 0),
    QosTime(0, 0),
    QosLiveliness.AUTOMATIC,
    QosTime(0, 0),
    False,
)


def is_latched(profiles: Sequence[Qos]) -> bool:
    """True if any recorded publisher offered transient local durability."""
    return any(q.durability == QosDurability.TRANSIENT_LOCAL for q in profiles)
