"""Message type names, rclpy message classes, and the definitions (text + RIHS01 hash) a bag stores.

rosbag2 and the ROS graph name types ``pkg/msg/Name``; ROS 1 style ``pkg/Name`` and DDS-mangled
``pkg::msg::dds_::Name_`` are accepted and normalised. There is no ``rosidl_runtime_py`` in the
PyPI wheels, so classes are imported directly (``pkg.msg`` module, attribute ``Name``).
"""
from __future__ import annotations

import importlib
import os
import re
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .errors import BagError

_PART = r"[A-Za-z][A-Za-z0-9_]*"
_FULL = re.compile(rf"^({_PART})/({_PART})/({_PART})$")
_SHORT = re.compile(rf"^({_PART})/({_PART})$")
_DDS = re.compile(rf"^({_PART})::({_PART})::dds_::({_PART})_$")


class UnknownMessageTypeError(BagError):
    """The message type is not installed (its Python package cannot be imported)."""


def normalize_type_name(name: str) -> str:
    """``pkg/msg/Name`` for any accepted spelling; ``ValueError`` for anything else."""
    name = name.strip()
    if m := _FULL.match(name):
        return name
    if m := _SHORT.match(name):
        return f"{m.group(1)}/msg/{m.group(2)}"
    if m := _DDS.match(name):
        return f"{m.group(1)}/{m.group(2)}/{m.group(3)}"
    raise ValueError(f"not a ROS 2 message type name: {name!r}")


def import_message_type(name: str) -> Any:
    """The rclpy message class for ``name`` (e.g. ``sensor_msgs/msg/LaserScan``).

    Also resolves generated inner types such as ``pkg/srv/Name_Event`` or
    ``pkg/action/Name_FeedbackMessage``. Raises ``UnknownMessageTypeError``.
    """
    try:
        full = normalize_type_name(name)
    except ValueError as exc:
        raise UnknownMessageTypeError(str(exc)) from None
    pkg, ns, typ = full.split("/")
    module_name = f"{pkg}.{ns}"
    try:
        module = importlib.import_module(module_name)
    except ImportError:
        raise UnknownMessageTypeError(
            f"message type {full!r} is not installed (cannot import {module_name})"
        ) from None
    cls = getattr(module, typ, None)
    if cls is None and "_" in typ:
        outer, _, inner = typ.rpartition("_")
        parent = getattr(module, outer, None)
        cls = getattr(parent, inner, None) or getattr(getattr(parent, "Impl", None), inner, None)
    if cls is None or not hasattr(type(cls), "_TYPE_SUPPORT"):
        raise UnknownMessageTypeError(f"message type {full!r} is not installed (no {typ} in {module_name})")
    return cls


class MessageDefinitions:
    """Message definitions for a bag's schemas: rosbags' Jazzy typestore plus installed ``.msg`` files.

    One instance per writer (it registers types it finds into its own typestore).
    """

    def __init__(self) -> None:
        self._store = get_typestore(Stores.ROS2_JAZZY)

    def _register_from_share(self, full: str, depth: int = 0) -> bool:
        """Register ``full`` and its dependencies from ``share/<pkg>/msg/<Name>.msg`` (ament index)."""
        if full in self._store.fielddefs:
            return True
        if depth > 32:
            return False
        pkg, ns, typ = full.split("/")
        for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
            path = Path(prefix) / "share" / pkg / ns / f"{typ}.msg"
            if path.is_file():
                try:
                    types = get_types_from_msg(path.read_text(encoding="utf-8"), full)
                    deps = _referenced_types(types[full]) - {full}
                    if not all(self._register_from_share(dep, depth + 1) for dep in deps):
                        return False
                    self._store.register(types)
                    return True
                except Exception:  # an unparsable .msg file: no definition
                    return False
        return False

    def definition(self, msgtype: str, rihs01: str | None = None) -> tuple[str, str]:
        """``(msgdef, rihs01)`` for ``msgtype``; ``('', rihs01 or '')`` if no definition is known.

        ``rihs01`` (the type hash the publisher announced) is preferred over a computed one.
        """
        full = normalize_type_name(msgtype)
        if full in self._store.fielddefs or self._register_from_share(full):
            try:
                msgdef, _ = self._store.generate_msgdef(full, ros_version=2)
                return msgdef, rihs01 or self._store.hash_rihs01(full)
            except Exception:  # incomplete dependency tree
                pass
        return "", rihs01 or ""


def _referenced_types(fields: Any) -> set[str]:
    """Complex type names referenced by rosbags field descriptions (nested tuples)."""
    found: set[str] = set()

    def walk(node: Any) -> None:
        if isinstance(node, str) and node.count("/") == 2:
            found.add(node)
        elif isinstance(node, tuple | list):
            for item in node:
                walk(item)

    walk(fields)
    return found
