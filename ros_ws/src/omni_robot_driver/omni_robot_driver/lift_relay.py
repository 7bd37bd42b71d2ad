"""The driver's `/driver/lift` service: a lift/lower request passed to the simulator's `/lift`.

The driver answers with the simulator's answer, after the core has seen it (it then plans with the
carried object's footprint). The request is awaited inside the service callback without blocking
the executor: the service, its client and the timeout timer share a reentrant callback group (in
the default mutually exclusive group the suspended callback would keep the client's response from
ever being handled). One request at a time; a request the core refuses, or made while the
simulator's service is not there, is answered at once.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from std_srvs.srv import SetBool

from .core import DriverCore


class LiftRelay:
    """`/driver/lift` (std_srvs/SetBool) passed through to `/lift`; `timeout_s()` is read per request (a
    run-time parameter), `saved()` is called once the core knows the outcome (the restart state)."""

    def __init__(self, node: Node, core: DriverCore, timeout_s: Callable[[], float], saved: Callable[[], None]) -> None:
        self.node = node
        self.core = core
        self.timeout_s = timeout_s
        self.saved = saved
        self.busy = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._group = ReentrantCallbackGroup()
        node.create_service(SetBool, "/driver/lift", self._on_lift, callback_group=self._group)
        self._client = node.create_client(SetBool, "/lift", callback_group=self._group)

    def _now_ns(self) -> int:
        return int(self.node.get_clock().now().nanoseconds)

    async def _on_lift(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        """Pass a lift/lower request to the simulator and return its answer (awaited, never blocking)."""
        refusal = self.core.lift_refusal(bool(request.data))
        if refusal is None and self.busy:
            refusal = "refused by the driver: another lift/lower request is in progress"
        if refusal is None and not self._client.service_is_ready():
            refusal = "refused by the driver: the simulator's /lift service is not available"
        if refusal is not None:
            response.success, response.message = False, refusal
            return response
        self.busy = True
        timeout = self.timeout_s()
        try:
            result = await self._call(self._client, SetBool.Request(data=bool(request.data)), timeout)
        finally:
            self.busy = False
        if result is None:
            response.success = False
            response.message = f"refused by the driver: no answer from /lift within {timeout:g} s"
            return response
        for line in self.core.lift_done(bool(request.data), bool(result.success), str(result.message),
                                        self._now_ns()):
            self.node.get_logger().info(line)
        self.saved()
        response.success, response.message = bool(result.success), str(result.message)
        return response

    async def _call(self, client: Any, request: Any, timeout: float) -> Any:
        """Await a service call for at most `timeout` s wall; None when no answer came."""
        call = client.call_async(request)
        done: Future = Future()

        def finish(*_: object) -> None:
            if not done.done():
                done.set_result(None)

        call.add_done_callback(finish)
        timer = self.node.create_timer(timeout, finish, clock=self._steady, callback_group=self._group)
        try:
            await done
        finally:
            self.node.destroy_timer(timer)
        if call.done():
            return call.result()
        client.remove_pending_request(call)
        return None
