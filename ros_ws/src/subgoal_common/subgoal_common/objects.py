"""A recognized object as perception reports it on `/objects`: the type every consumer shares."""
from __future__ import annotations

from dataclasses import dataclass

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
