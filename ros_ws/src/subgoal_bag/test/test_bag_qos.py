"""QoS profiles <-> rosbag2 metadata (Jazzy, version 9), and the recorder's and player's QoS choices."""
from __future__ import annotations

import pytest
import yaml
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from subgoal_bag import qos as bq

INF = Duration(nanoseconds=2**63 - 1)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def offered(profile: QoSProfile) -> Qos:
    """What rmw reports for a remote publisher: history unknown, depth 0, infinite durations."""
    p = QoSProfile(
        history=HistoryPolicy.UNKNOWN, depth=0, reliability=profile.reliability,
        durability=profile.durability, deadline=INF, lifespan=INF,
        liveliness=LivelinessPolicy.AUTOMATIC, liveliness_lease_duration=INF,
    )
    return bq.qos_from_rclpy(p)


@pytest.mark.parametrize("profile", [
    qos_profile_sensor_data,
    LATCHED,
    QoSProfile(depth=10),
    QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, deadline=Duration(seconds=1, nanoseconds=5),
               lifespan=Duration(seconds=3), liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
               liveliness_lease_duration=Duration(nanoseconds=7), avoid_ros_namespace_conventions=True),
])
def test_rclpy_yaml_round_trip(profile: QoSProfile) -> None:
    q = bq.qos_from_rclpy(profile)
    text = bq.qos_to_yaml([q, q])
    back = bq.qos_from_yaml(text)
    assert back == [q, q]
    # ... and through metadata.yaml's list form
    assert bq.qos_from_yaml(yaml.safe_load(yaml.safe_dump(bq.qos_to_dicts([q])))) == [q]
    again = bq.qos_to_rclpy(back[0])
    assert again.reliability == profile.reliability
    assert again.durability == profile.durability
    assert again.deadline == profile.deadline and again.lifespan == profile.lifespan
    assert again.liveliness == profile.liveliness
    assert again.liveliness_lease_duration == profile.liveliness_lease_duration
    assert again.avoid_ros_namespace_conventions == profile.avoid_ros_namespace_conventions
    if profile.history != HistoryPolicy.SYSTEM_DEFAULT:
        assert again.history == profile.history and again.depth == profile.depth


def test_jazzy_format_names_and_infinity() -> None:
    """Version 9 writes policy names and RMW_DURATION_INFINITE as 9223372036 s 854775807 ns."""
    d = bq.qos_to_dicts([offered(qos_profile_sensor_data)])[0]
    assert d["history"] == "unknown" and d["depth"] == 0
    assert d["reliability"] == "best_effort" and d["durability"] == "volatile"
    assert d["liveliness"] == "automatic"
    assert d["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert set(d) == {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
                      "liveliness_lease_duration", "avoid_ros_namespace_conventions"}


def test_reads_older_integer_format_and_foxy_infinity() -> None:
    """Version <= 8 bags (Humble, Iron) store integers; Foxy-era Fast DDS wrote 2147483647/4294967295."""
    old = (
        "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n"
        "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  lifespan:\n    sec: 0\n    nsec: 0\n  liveliness: 1\n"
        "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
        "  avoid_ros_namespace_conventions: false\n"
    )
    [q] = bq.qos_from_yaml(old)
    assert q.reliability == QosReliability.RELIABLE and q.durability == QosDurability.TRANSIENT_LOCAL
    assert q.deadline == QosTime(9223372036, 854775807)
    assert q.lifespan == QosTime(0, 0)
    assert bq.qos_to_rclpy(q).deadline == INF


@pytest.mark.parametrize("bad", ["[", "- {history: 1}", "- 7"])
def test_malformed_yaml_is_value_error(bad: str) -> None:
    with pytest.raises(ValueError, match="offered_qos_profiles"):
        bq.qos_from_yaml(bad)


def test_empty_means_no_profiles() -> None:
    assert bq.qos_from_yaml("") == [] and bq.qos_from_yaml(None) == [] and bq.qos_to_yaml([]) == ""


def test_subscription_adapts_to_offers() -> None:
    be, rel, lat = (offered(p) for p in (qos_profile_sensor_data, QoSProfile(depth=10), LATCHED))
    s = bq.subscription_qos([be], 100)
    assert (s.reliability, s.durability, s.depth) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE, 100)
    s = bq.subscription_qos([lat], 7)
    assert (s.reliability, s.durability) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    s = bq.subscription_qos([lat, be], 7)  # mixed: the least strict, so every publisher connects
    assert (s.reliability, s.durability) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    s = bq.subscription_qos([lat, rel], 7)
    assert (s.reliability, s.durability) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
    assert bq.is_weaker_request(bq.subscription_qos([lat, be], 1), bq.subscription_qos([lat], 1))
    assert not bq.is_weaker_request(bq.subscription_qos([lat], 1), bq.subscription_qos([be], 1))


def test_playback_offers() -> None:
    be, lat = offered(qos_profile_sensor_data), offered(LATCHED)
    p = bq.playback_qos([be])
    assert (p.reliability, p.durability) == (ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE)
    assert (p.history, p.depth) == (HistoryPolicy.KEEP_LAST, bq.DEFAULT_PLAYBACK_DEPTH)  # unknown history
    p = bq.playback_qos([lat, lat])
    assert (p.reliability, p.durability) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    p = bq.playback_qos([be, lat])  # mixed: an offer every original subscriber can match
    assert (p.reliability, p.durability) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL)
    p = bq.playback_qos([])
    assert (p.reliability, p.durability, p.depth) == (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 10)
    known = Qos(QosHistory.KEEP_LAST, 3, QosReliability.RELIABLE, QosDurability.VOLATILE, QosTime(0, 0),
                QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
    assert bq.playback_qos([known]).depth == 3
    assert bq.is_latched([be, lat]) and not bq.is_latched([be])


def test_describe() -> None:
    assert bq.describe([]) == "-"
    assert bq.describe([offered(LATCHED)]) == "reliable/transient_local"
    assert bq.describe([offered(LATCHED)] * 2) == "reliable/transient_local x2"
