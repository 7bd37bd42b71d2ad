"""A small Foxglove WebSocket client: what a bridge advertises and how many messages arrive per topic.

    python -m subgoal_bringup.foxglove_client [--url ws://127.0.0.1:8765] [--seconds 10] [--topics T ...]

Used by the live test and the bridge benchmark, and handy to see whether a bridge serves what the
Foxglove app would show. Speaks the protocol's JSON control messages (`serverInfo`, `advertise`,
`subscribe`) and reads binary `messageData` frames (opcode 1: subscription id u32, log time u64,
payload), with the `websockets` library. A subscription the server answers with "Unknown channel ID"
is sent again 0.2 s later (foxglove-sdk 0.30.3 can advertise a channel a moment before it accepts
subscriptions to it when it is busy).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import struct
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
MESSAGE_DATA = 0x01
Payload = bytes  # `Observed.bytes` is a field name


@dataclass
class Observed:
    """What a client saw: channels advertised (topic -> schema name) and per topic the messages."""

    advertised: dict[str, str] = field(default_factory=dict)
    first_message_s: dict[str, float] = field(default_factory=dict)  # wall s after `started`
    counts: dict[str, int] = field(default_factory=dict)
    bytes: dict[str, int] = field(default_factory=dict)
    last: dict[str, Payload] = field(default_factory=dict)  # per topic the newest payload
    last_log_time: dict[str, int] = field(default_factory=dict)  # and its log time (ns)
    started: float = field(default_factory=time.monotonic)
    connected_s: float | None = None


async def watch(url: str, seconds: float, topics: Sequence[str] | None = None, connect_timeout_s: float = 60.0,
                observed: Observed | None = None, until_all: Sequence[str] = (),
                until: Callable[[Observed], bool] | None = None) -> Observed:
    """Connect (retrying until `connect_timeout_s`), subscribe to `topics` (all when None) as they are
    advertised, and count messages for `seconds` after connecting, or until every topic of
    `until_all` has a message and `until` (if given) says so."""
    import websockets

    obs = observed or Observed()
    deadline = time.monotonic() + connect_timeout_s
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=list(SUBPROTOCOLS),  # type: ignore[arg-type]
                                          max_size=None, open_timeout=5)
            break
        except (TimeoutError, OSError, websockets.InvalidHandshake):
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.5)
    obs.connected_s = time.monotonic() - obs.started
    by_sub: dict[int, str] = {}
    sub_of_channel: dict[int, int] = {}
    retry: dict[int, float] = {}  # channel id -> when to subscribe again
    next_id = 1
    end = time.monotonic() + seconds
    async with ws:
        while time.monotonic() < end:
            if ((until_all or until is not None) and all(t in obs.first_message_s for t in until_all)
                    and (until is None or until(obs))):
                break
            due = [c for c, t in retry.items() if t <= time.monotonic()]
            if due:
                for c in due:
                    del retry[c]
                await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                    {"id": sub_of_channel[c], "channelId": c} for c in due]}))
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=max(0.05, min(0.2, end - time.monotonic())))
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                text = str(msg.get("message", ""))
                if msg.get("op") == "status" and text.startswith("Unknown channel ID:"):
                    channel = int(text.rsplit(":", 1)[1])
                    if channel in sub_of_channel:
                        retry[channel] = time.monotonic() + 0.2
                    continue
                if msg.get("op") == "advertise":
                    subs = []
                    for ch in msg.get("channels", []):
                        obs.advertised[ch["topic"]] = ch.get("schemaName", "")
                        if topics is None or ch["topic"] in topics:
                            by_sub[next_id] = ch["topic"]
                            sub_of_channel[int(ch["id"])] = next_id
                            subs.append({"id": next_id, "channelId": ch["id"]})
                            next_id += 1
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                continue
            if frame and frame[0] == MESSAGE_DATA and len(frame) >= 13:
                (sub,) = struct.unpack_from("<I", frame, 1)
                topic = by_sub.get(sub)
                if topic is None:
                    continue
                obs.first_message_s.setdefault(topic, time.monotonic() - obs.started)
                obs.counts[topic] = obs.counts.get(topic, 0) + 1
                obs.bytes[topic] = obs.bytes.get(topic, 0) + len(frame) - 13
                obs.last[topic] = bytes(frame[13:])
                (obs.last_log_time[topic],) = struct.unpack_from("<Q", frame, 5)
    return obs


def main(args: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="foxglove_client", description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--url", default="ws://127.0.0.1:8765")
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--topics", nargs="+")
    ns = p.parse_args(args)
    try:
        obs = asyncio.run(watch(ns.url, ns.seconds, ns.topics, connect_timeout_s=5.0))
    except (TimeoutError, OSError) as exc:
        print(f"foxglove_client: error: cannot connect to {ns.url}: {exc}", file=sys.stderr)
        return 2
    for topic in sorted(obs.advertised):
        print(f"{topic:32s} {obs.advertised[topic]:36s} {obs.counts.get(topic, 0):6d} msgs "
              f"{obs.bytes.get(topic, 0) / 1e6:8.2f} MB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
