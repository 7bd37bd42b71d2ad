"""A recognized object as perception reports it on `/objects`: the type every consumer shares."""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import InputError
from .geometry import FloatArray


@dataclass(frozen=True)
class RecognizedObject:
    """One object of perception's `/objects`: estimated pose and what its QR code said."""

    id: str
    pose: FloatArray  # (3,) map frame
    size: tuple[float, float]
    target: FloatArray  # (3,) its goal configuration
    holding: FloatArray  # (3,) robot pose in the object frame when lifting
    stamp: float | None = None  # s (ROS time) of the latest sighting in the pose; None: not given


def recognized_object(oid: str, pose: tuple[float, float, float], info: Mapping[str, Any]) -> RecognizedObject:
    """An /objects entry as a RecognizedObject: the pose of its CUBE and what its objects_info JSON says
    (target, holding, size, optional stamp); InputError (kind "objects") naming what is missing or bad."""
    try:
        target = np.array(info["target"], dtype=np.float64).reshape(3)
        holding = np.array(info["holding"], dtype=np.float64).reshape(3)
        size = (float(info["size"][0]), float(info["size"][1]))
        stamp = None if info.get("stamp") is None else float(info["stamp"])
    except (ValueError, KeyError, TypeError, IndexError) as exc:
        raise InputError(f"object {oid}: bad objects_info JSON ({type(exc).__name__}: {exc})", "objects") from None
    if not (np.isfinite(target).all() and np.isfinite(holding).all() and all(map(math.isfinite, size))
            and (stamp is None or math.isfinite(stamp))):
        raise InputError(f"object {oid}: non-finite values in its objects_info", "objects")
    return RecognizedObject(oid, np.array(pose, dtype=np.float64), size, target, holding, stamp)
