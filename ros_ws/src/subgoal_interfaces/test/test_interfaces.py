"""Every interface of subgoal_interfaces (and of the tf2_msgs fallback, where it is built) imports from the
colcon build, serialises with rclpy and round-trips, and rosbags reads the same bytes from the .msg
definitions alone (what a bag reader without our package does).

Needs the package built (`make setup`, or colcon build of ros_ws): the root conftest loads it from
ros_ws/install (tests/support/workspace_interfaces.py). No DDS: serialisation needs no middleware.
"""
from __future__ import annotations

import array
import importlib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

PKG_DIR = Path(__file__).resolve().parent.parent
PACKAGE = PKG_DIR.name
FALLBACK_TF2 = PKG_DIR.parent.parent / "fallback" / "tf2_msgs"
SEQ = "sequence<"
INT_RANGES = {"uint8": (0, 255), "octet": (0, 255), "int8": (-128, 127), "uint16": (0, 65535),
              "int16": (-32768, 32767), "uint32": (0, 2**32 - 1), "int32": (-(2**31), 2**31 - 1),
              "uint64": (0, 2**63), "int64": (-(2**63), 2**63 - 1)}


def definitions(pkg_dir: Path, kind: str) -> list[str]:
    return sorted(p.stem for p in (pkg_dir / kind).glob(f"*.{kind}"))


def interface_module(package: str, kind: str) -> Any:
    try:
        return importlib.import_module(f"{package}.{kind}")
    except ImportError as exc:  # an honest failure: the package was not built
        pytest.fail(f"{package}.{kind} does not import ({exc}): build ros_ws first (make setup)")


def fill(msg: Any, rng: np.random.Generator, depth: int = 0) -> Any:
    """`msg` with every field set to a random value of its type (nested messages and sequences too)."""
    for name, ftype in msg.get_fields_and_field_types().items():
        setattr(msg, name, value_of(ftype, getattr(msg, name), rng, depth))
    return msg


def value_of(ftype: str, current: Any, rng: np.random.Generator, depth: int) -> Any:
    if ftype.startswith(SEQ):
        inner = ftype[len(SEQ):-1].split(",")[0]
        n = int(rng.integers(1, 4)) if depth < 2 else 0
        if inner in INT_RANGES or inner in ("float", "double"):
            values = [scalar(inner, rng) for _ in range(n)]
            return array.array(current.typecode, values) if isinstance(current, array.array) else values
        return [value_of(inner, None, rng, depth + 1) for _ in range(n)]
    if ftype.endswith("]"):  # a fixed-size array, e.g. uint8[16] (a goal's UUID)
        inner, size = ftype[:-1].split("[")
        return np.array([scalar(inner, rng) for _ in range(int(size))], dtype=NUMPY[inner])
    if "/" in ftype:
        return fill(message_class(ftype)(), rng, depth + 1)
    return scalar(ftype, rng)


def message_class(ftype: str) -> Any:
    """The class of a nested field type `pkg/Name`: a message, or an action's part (`pkg/GoTo_Feedback`)."""
    pkg, name = ftype.split("/")
    module = importlib.import_module(f"{pkg}.msg")
    if hasattr(module, name):
        return getattr(module, name)
    action, _, part = name.rpartition("_")
    return getattr(getattr(importlib.import_module(f"{pkg}.action"), action), part)


def scalar(ftype: str, rng: np.random.Generator) -> Any:
    if ftype == "boolean":
        return bool(rng.integers(0, 2))
    if ftype == "string":
        return "".join(rng.choice(list("ABCxyz_-0123"), size=int(rng.integers(0, 8))))
    if ftype in ("float", "double"):
        return float(np.float32(rng.uniform(-10, 10)))  # exact in float32 too
    if ftype in INT_RANGES:
        lo, hi = INT_RANGES[ftype]
        return int(rng.integers(lo, hi, endpoint=True, dtype=np.int64 if ftype != "uint64" else np.uint64))
    raise AssertionError(f"no random value for field type {ftype}")


def as_plain(msg: Any) -> Any:
    """A message as nested dicts and lists (rclpy's and rosbags' alike), for comparing field by field."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: as_plain(getattr(msg, k)) for k in msg.get_fields_and_field_types()}
    if hasattr(msg, "__dataclass_fields__"):
        return {k: as_plain(getattr(msg, k)) for k in msg.__dataclass_fields__
                if k != "__msgtype__" and not k.isupper()}  # constants are class attributes there
    if isinstance(msg, list | tuple | array.array | np.ndarray):
        return [as_plain(v) for v in msg]
    if isinstance(msg, np.generic):
        return msg.item()
    return msg


def to_rosbags(msg: Any, store: Any, typename: str) -> Any:
    """The rosbags message of `msg` (an rclpy message of `typename`)."""
    cls = store.types[typename]
    fields = msg.get_fields_and_field_types()
    kwargs: dict[str, Any] = {}
    for name, ftype in fields.items():
        value = getattr(msg, name)
        if ftype.startswith(SEQ):
            inner = ftype[len(SEQ):-1]
            if "/" in inner:
                kwargs[name] = [to_rosbags(v, store, msg_type(inner)) for v in value]
            else:
                kwargs[name] = np.array(list(value), dtype=NUMPY[inner]) if inner in NUMPY else list(value)
        elif "/" in ftype:
            kwargs[name] = to_rosbags(value, store, msg_type(ftype))
        else:
            kwargs[name] = value
    return cls(**kwargs)


NUMPY = {"uint8": np.uint8, "octet": np.uint8, "int8": np.int8, "uint16": np.uint16, "int16": np.int16,
         "uint32": np.uint32, "int32": np.int32, "uint64": np.uint64, "int64": np.int64, "float": np.float32,
         "double": np.float64, "boolean": np.bool_}


def msg_type(ftype: str) -> str:
    pkg, name = ftype.split("/")
    return f"{pkg}/msg/{name}"


MSGS = definitions(PKG_DIR, "msg")
SRVS = definitions(PKG_DIR, "srv")
ACTIONS = definitions(PKG_DIR, "action")


def test_the_package_defines_what_the_graph_says() -> None:
    assert {"RecognizedObject", "RecognizedObjectArray", "ExecutiveState", "ExplorationState", "RunEvent",
            "DriverState", "ObjectError", "Task"} <= set(MSGS)
    assert set(ACTIONS) == {"GoTo", "RunMission", "Rearrange"} and SRVS == ["Lift"]


@pytest.mark.parametrize("name", MSGS)
def test_message_round_trips_through_rclpy_serialisation(name: str) -> None:
    cls = getattr(interface_module(PACKAGE, "msg"), name)
    rng = np.random.default_rng(len(name))
    msg = fill(cls(), rng)
    data = serialize_message(msg)
    back = deserialize_message(data, cls)
    assert back == msg and as_plain(back) == as_plain(msg)
    assert serialize_message(cls()) != data  # the random values are on the wire


def test_message_constants_are_distinct_enums() -> None:
    msg = interface_module(PACKAGE, "msg")
    action = interface_module(PACKAGE, "action")
    for cls, prefix in ((msg.RunEvent, "KIND_"), (msg.ExecutiveState, "STATE_"), (msg.ExplorationState, "STATE_"),
                        (msg.DriverState, "STATE_"), (msg.Task, "PURPOSE_"), (action.GoTo.Result, "CODE_"),
                        (action.GoTo.Feedback, "STATE_")):
        values = {k: getattr(cls, k) for k in dir(cls) if k.startswith(prefix) and k.isupper()}
        assert len(values) >= 2 and len(set(values.values())) == len(values), (cls, values)
    codes = action.GoTo.Result
    assert {codes.CODE_REACHED, codes.CODE_BLOCKED, codes.CODE_REFUSED, codes.CODE_ABORTED} == {0, 1, 2, 3}
    event = msg.RunEvent()
    assert (event.series, event.index, event.remaining) == (-1, -1, -1)  # "none" by default


@pytest.mark.parametrize("name", SRVS)
def test_service_request_and_response_round_trip(name: str) -> None:
    srv = getattr(interface_module(PACKAGE, "srv"), name)
    rng = np.random.default_rng(7)
    for cls in (srv.Request, srv.Response):
        msg = fill(cls(), rng)
        assert deserialize_message(serialize_message(msg), cls) == msg


@pytest.mark.parametrize("name", ACTIONS)
def test_action_goal_result_feedback_round_trip(name: str) -> None:
    action = getattr(interface_module(PACKAGE, "action"), name)
    rng = np.random.default_rng(11)
    for cls in (action.Goal, action.Result, action.Feedback, action.Impl.FeedbackMessage,
                action.Impl.SendGoalService.Request, action.Impl.GetResultService.Response):
        msg = fill(cls(), rng)
        assert deserialize_message(serialize_message(msg), cls) == msg, cls


def test_rosbags_reads_our_bytes_from_the_msg_definitions() -> None:
    """A bag reader with only the .msg text (as a bag stores it) decodes what rclpy wrote, and rclpy decodes
    what it writes: the definitions and the generated code agree."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name in MSGS:
        types.update(get_types_from_msg((PKG_DIR / "msg" / f"{name}.msg").read_text(), f"{PACKAGE}/msg/{name}"))
    store.register(types)
    module = interface_module(PACKAGE, "msg")
    for name in MSGS:
        typename = f"{PACKAGE}/msg/{name}"
        msg = fill(getattr(module, name)(), np.random.default_rng(3 + len(name)))
        data = bytes(serialize_message(msg))
        decoded = store.deserialize_cdr(data, typename)
        assert as_plain(decoded) == as_plain(msg), name
        # and what rosbags writes from the definitions, rclpy reads back (bytes may differ in padding only)
        written = bytes(store.serialize_cdr(to_rosbags(msg, store, typename), typename))
        assert len(written) == len(data) and deserialize_message(written, type(msg)) == msg, name


def test_tf2_msgs_imports_and_matches_its_definition() -> None:
    """tf2_msgs/TFMessage imports (the real package, or our fallback where the wheels have none) and its bytes
    are what rosbags' built-in Jazzy definition reads: /tf from tf_broadcaster is the standard message."""
    tf2 = interface_module("tf2_msgs", "msg")
    msg = fill(tf2.TFMessage(), np.random.default_rng(5))
    data = bytes(serialize_message(msg))
    store = get_typestore(Stores.ROS2_JAZZY)
    assert as_plain(store.deserialize_cdr(data, "tf2_msgs/msg/TFMessage")) == as_plain(msg)
    if FALLBACK_TF2.is_dir():
        text = (FALLBACK_TF2 / "msg" / "TFMessage.msg").read_text()
        assert "geometry_msgs/TransformStamped[] transforms" in text.splitlines()
