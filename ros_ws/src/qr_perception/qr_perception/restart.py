"""A restarted perception node's recognized objects, from its state file or from the graph
(docs/restart.md).

Perception's own `/objects` is latched, but that copy dies with the process; the executive keeps
it (`/executive/keep/objects`, the same MarkerArray). A node started by hand with nothing but
`use_sim_time` reads that copy back before it publishes anything, so the driver and the executive
never see an object vanish and no object is recognized anew. Each object's payload is checked
again as if read from a code; its weight (not on the wire) is taken as the number of sightings,
capped at `max_weight`.
"""
from __future__ import annotations

from typing import Any

from subgoal_common.payload import Payload, encode_payload
from subgoal_common.statefile import StateError, read_state
from subgoal_ros.conversions import objects_from_msg
from subgoal_ros.graph import keep_topic, learn
from visualization_msgs.msg import MarkerArray

from .params import Config
from .tracker import ObjectTracker

KEEPER = "executive"
KEPT_OBJECTS = keep_topic(KEEPER, "/objects")
GRAPH_TOPICS: dict[str, type] = {KEPT_OBJECTS: MarkerArray}


def _floats(v: Any, n: int, what: str) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n or not all(isinstance(x, int | float) for x in v):
        raise StateError(f"{KEPT_OBJECTS}: {what} is not {n} numbers")
    return tuple(float(x) for x in v)


def state_from_objects(msg: MarkerArray, max_weight: float) -> dict[str, Any]:
    """The tracker state (`ObjectTracker.restore`'s input) of a kept /objects message. StateError
    naming the first object that cannot be taken back."""
    objects, problems = objects_from_msg(msg)
    if problems:
        raise StateError(f"{KEPT_OBJECTS}: {problems[0]}")
    out = []
    for o in objects:
        info = o.info
        faces, seen = info.get("faces"), info.get("seen")
        if not isinstance(faces, list) or not isinstance(seen, int) or seen < 1:
            raise StateError(f"{KEPT_OBJECTS}: object {o.id}: objects_info lacks faces or seen")
        size = _floats(info.get("size"), 2, f"object {o.id} size")
        target = _floats(info.get("target"), 3, f"object {o.id} target")
        holding = _floats(info.get("holding"), 3, f"object {o.id} holding")
        face = min((f for f in faces if isinstance(f, int)), default=0)
        payload = Payload(id=o.id, face=face, size=(size[0], size[1]), target=(target[0], target[1], target[2]),
                          holding=(holding[0], holding[1], holding[2]))
        stamp = info.get("stamp")
        stamp = float(stamp) if isinstance(stamp, int | float) else 0.0
        out.append({"payload": encode_payload(payload), "pose": list(o.pose), "weight": float(min(seen, max_weight)),
                    "index": o.index, "faces": faces, "seen": seen, "last_stamp": stamp, "pose_stamp": stamp})
    return {"objects": out}


def restore(objects: ObjectTracker, cfg: Config, context: Any, log: Any) -> bool:
    """A restart: the recognized objects back into `objects` from `state_file` if one is given, else
    from the graph (the executive's copy of /objects). True when something was restored; a state
    that cannot be used is one warning line (`log`), and the node starts with no objects."""
    origin, state = cfg.state_file, None
    try:
        if cfg.state_file:
            state = read_state(cfg.state_file, "perception")
        else:
            kept = learn("perception", {}, GRAPH_TOPICS, KEEPER, context).messages.get(KEPT_OBJECTS)
            origin, state = KEPT_OBJECTS, None if kept is None else state_from_objects(kept, cfg.max_weight)
        ids = [] if state is None else objects.restore(state)
    except StateError as exc:
        log.warning(f"starting with no objects: {exc}")
        return False
    if ids:
        log.info(f"restarted: {len(ids)} recognized object(s) back from {origin}: {', '.join(ids)}")
    return state is not None
