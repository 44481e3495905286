"""The mission service: the client side of the MAVLink mission protocol
(https://mavlink.io/en/services/mission.html).

Upload with MISSION_COUNT, answering each MISSION_REQUEST_INT (or MISSION_REQUEST) with
MISSION_ITEM_INT until MISSION_ACK; the vehicle drives re-requests, the bridge repeats
MISSION_COUNT if the first request never comes. Download with MISSION_REQUEST_LIST and one
MISSION_REQUEST_INT per item, re-requesting after ``item_timeout_s``; ends with MISSION_ACK. The
downloaded items are compared item by item with the uploaded ones
(:func:`linksim.flight.mission_builder.compare_missions`). The same transfers carry a fence or
rally points with ``mission_type`` FENCE or RALLY (MAVLink 2's mission types).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

from linksim.flight.bridge.connection import AUTOPILOT_COMPONENT_ID, BridgeError, Connection, result_name
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.mission_items import MissionItem


def _of_type(msg, mission_type: int) -> bool:
    return getattr(msg, "mission_type", 0) == mission_type


@dataclass
class _Upload:
    """One upload transfer in progress, fed by the vehicle's requests."""

    items: list
    mission_type: int = 0
    ack: object = None
    requested: set = field(default_factory=set)
    last: float = field(default_factory=time.monotonic)


class MissionService(Connection):
    """Mission upload and download."""

    #: Whole-upload attempts when the vehicle cancels a transfer (its re-requests ran out, e.g. on
    #: a lossy link); the mission protocol leaves restarting the operation to the ground station.
    UPLOAD_ATTEMPTS = 3

    def upload_mission(self, items, mission_type: int = 0) -> float:
        """Upload ``items`` (MissionItem of ``mission_type``); returns the wall time taken (raises
        on failure)."""
        start = time.monotonic()
        for attempt in range(1, self.UPLOAD_ATTEMPTS + 1):
            ack = self._upload_once(list(items), mission_type)
            if ack.type != mavlink.MAV_MISSION_OPERATION_CANCELLED:
                break
        if ack.type != mavlink.MAV_MISSION_ACCEPTED:
            tries = f" after {attempt} attempts" if attempt > 1 else ""
            what = {0: "mission", 1: "fence", 2: "rally point"}.get(mission_type, "mission")
            raise BridgeError(f"vehicle rejected the {what} upload{tries}: "
                              f"{result_name('MAV_MISSION_RESULT', ack.type)}")
        return time.monotonic() - start

    def _send_item(self, item: MissionItem) -> None:
        self.conn.mav.send(item.as_int_message(self.target_system, AUTOPILOT_COMPONENT_ID))

    def _send_count(self, n: int, mission_type: int = 0) -> None:
        self.send("mission_count_send", self.target_system, AUTOPILOT_COMPONENT_ID, n, mission_type)

    def _upload_once(self, items, mission_type: int = 0):
        """One MISSION_COUNT ... MISSION_ACK transfer; returns the vehicle's MISSION_ACK."""
        up = _Upload(items, mission_type)

        def on_msg(msg):
            mtype = msg.get_type()
            if mtype in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and _of_type(msg, mission_type):
                if 0 <= msg.seq < len(items):
                    self._send_item(items[msg.seq])
                    up.requested.add(msg.seq)
                    up.last = time.monotonic()
            elif mtype == "MISSION_ACK" and _of_type(msg, mission_type):
                up.ack = msg

        deadline = time.monotonic() + self.mission_timeout_s
        self.add_listener(on_msg)
        try:
            self._send_count(len(items), mission_type)
            while up.ack is None:
                self.pump(wait_s=0.002)
                self._upload_repeat(up, deadline)
        finally:
            self.remove_listener(on_msg)
        return up.ack

    def _upload_repeat(self, up: _Upload, deadline: float) -> None:
        """Say again what the vehicle seems not to have heard; raise past the deadline."""
        now = time.monotonic()
        if not up.requested and now - up.last > 1.0:
            # the count (or the first request) was lost: say it again
            self._send_count(len(up.items), up.mission_type)
            up.last = now
        elif len(up.items) - 1 in up.requested and now - up.last > 0.5:
            # the final item or its MISSION_ACK was lost: the spec has the sender repeat the last
            # item, which the vehicle acknowledges again
            self._send_item(up.items[-1])
            up.last = now
        if now > deadline:
            raise BridgeError(f"mission upload did not finish within {self.mission_timeout_s:g} s "
                              f"({len(up.requested)} of {len(up.items)} items requested)")

    def download_mission(self, mission_type: int = 0) -> tuple[list, float]:
        """Download the vehicle's mission (or fence, rally points: ``mission_type``); returns
        (MissionItem list, wall time)."""
        start = time.monotonic()
        deadline = start + self.mission_timeout_s
        got: dict[int, object] = {}
        count = {"n": None}

        def on_msg(msg):
            if not _of_type(msg, mission_type):
                return
            if msg.get_type() == "MISSION_COUNT":
                count["n"] = msg.count
            elif msg.get_type() == "MISSION_ITEM_INT":
                got[msg.seq] = msg

        self.add_listener(on_msg)
        try:
            self._request_until(lambda: count["n"] is not None, deadline, self.item_timeout_s * 4,
                                "the vehicle never sent MISSION_COUNT", 0.002,
                                "mission_request_list_send", mission_type)
            for seq in range(count["n"]):
                self._request_until(lambda: seq in got, deadline, self.item_timeout_s,
                                    f"item {seq} of {count['n']} never arrived", 0.001,
                                    "mission_request_int_send", seq, mission_type)
            self.send("mission_ack_send", self.target_system, AUTOPILOT_COMPONENT_ID,
                      mavlink.MAV_MISSION_ACCEPTED, mission_type)
        finally:
            self.remove_listener(on_msg)
        items = [replace(MissionItem.from_message(got[s]), current=0) for s in range(count["n"])]
        return items, time.monotonic() - start

    def _request_until(self, done, deadline: float, resend_s: float, what: str, wait_s: float,
                       method: str, *args) -> None:
        """Send ``method(target, component, *args)`` every ``resend_s`` until ``done()``."""
        while not done():
            self.send(method, self.target_system, AUTOPILOT_COMPONENT_ID, *args)
            resend = time.monotonic() + resend_s
            while not done() and time.monotonic() < resend:
                self.pump(wait_s=wait_s)
            if time.monotonic() > deadline:
                raise BridgeError(f"mission download: {what}")
