"""Mission items, their validation, and the vehicle side of the MAVLink mission protocol.

Protocol (https://mavlink.io/en/services/mission.html), vehicle side:

- upload: GCS ``MISSION_COUNT`` -> vehicle ``MISSION_REQUEST_INT(0)`` -> GCS ``MISSION_ITEM_INT(0)``
  -> ... -> vehicle ``MISSION_ACK``. The vehicle drives the transfer: it re-requests the expected
  item after ``request_timeout`` s of wall time without it, at most ``max_retries`` times, then
  cancels with ``MISSION_ACK(MAV_MISSION_OPERATION_CANCELLED)`` and keeps the old mission. A
  client answering with the float ``MISSION_ITEM`` is then asked with ``MISSION_REQUEST``.
  Out-of-order items are ignored and the expected one re-requested; a repeated final item (the
  client lost our ACK) is acknowledged again. Each item is validated as it arrives; the first
  bad one ends the upload with the specific ``MAV_MISSION_*`` error.
- download: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT``; each ``MISSION_REQUEST_INT`` (or
  ``MISSION_REQUEST``) is answered with ``MISSION_ITEM_INT`` (or ``MISSION_ITEM``); the client
  drives retries.
- ``MISSION_CLEAR_ALL`` -> ``MISSION_ACK``; ``MISSION_SET_CURRENT`` -> ``MISSION_CURRENT``.
- ``mission_type``: MISSION is stored and flown; FENCE and RALLY (when the autopilot registers
  them, :class:`MissionKind`) are stored separately and go through the same upload, download
  and clear, each item validated as it arrives and the whole list once complete (a polygon
  with fewer vertices than its count is refused); a type the autopilot does not register is
  refused with ``MAV_MISSION_UNSUPPORTED`` (download: 0 items; clear: accepted).
  ``MISSION_CLEAR_ALL`` with ``MAV_MISSION_TYPE_ALL`` clears every type.
- ArduPilot flavour: seq 0 is home. It is stored but never flown; a download returns the
  current home there (frame GLOBAL, altitude AMSL), as ArduPilot does.

Wall-clock timeouts are used because the transfer is between real processes over a real link.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, replace
from functools import partial
from typing import Callable

from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import Origin, deg_e7
from linksim.mavproto.mission_items import (DO_CHANGE_SPEED, DO_COMMANDS, GLOBAL_FRAMES, NAV_COMMANDS, NAV_DELAY,
                                            NAV_LOITER_TIME, NAV_WAYPOINT, POSITION_FRAMES,
                                            POSITIONED_COMMANDS, MissionItem)
from linksim.mock_autopilot.routing import Route

#: What the mock accepts in a mission.
SUPPORTED_FRAMES = POSITION_FRAMES + (mavlink.MAV_FRAME_MISSION,)
SUPPORTED_COMMANDS = NAV_COMMANDS + DO_COMMANDS

#: Most items one mission may hold (MAV_MISSION_NO_SPACE above).
MAX_ITEMS = 5000


def validate_item(item: MissionItem) -> int:
    """The MAV_MISSION_* result for one mission item (MAV_MISSION_ACCEPTED if it is flyable)."""
    if item.command not in SUPPORTED_COMMANDS:
        return mavlink.MAV_MISSION_UNSUPPORTED
    if item.frame not in SUPPORTED_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if item.command in POSITIONED_COMMANDS and item.frame not in POSITION_FRAMES:
        return mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if item.frame in POSITION_FRAMES and item.command in NAV_COMMANDS:
        if not item.int_form and not (math.isfinite(item.x) and math.isfinite(item.y)) \
                and item.command in POSITIONED_COMMANDS:
            return mavlink.MAV_MISSION_INVALID_PARAM5_X if not math.isfinite(item.x) \
                else mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if item.frame in GLOBAL_FRAMES:
            lat, lon = item.x_float(), item.y_float()
            if math.isfinite(lat) and not -90.0 <= lat <= 90.0:
                return mavlink.MAV_MISSION_INVALID_PARAM5_X
            if math.isfinite(lon) and not -180.0 <= lon <= 180.0:
                return mavlink.MAV_MISSION_INVALID_PARAM6_Y
        if item.command in POSITIONED_COMMANDS and not math.isfinite(item.z):
            return mavlink.MAV_MISSION_INVALID_PARAM7
    if item.command == NAV_WAYPOINT:
        if math.isfinite(item.param1) and item.param1 < 0:
            return mavlink.MAV_MISSION_INVALID_PARAM1  # hold time
        if math.isfinite(item.param2) and item.param2 < 0:
            return mavlink.MAV_MISSION_INVALID_PARAM2  # acceptance radius
    if item.command in (NAV_LOITER_TIME, NAV_DELAY) \
            and not (math.isfinite(item.param1) and item.param1 >= 0):
        # a time in s: NAV_DELAY's time of day (param1 = -1, hh:mm:ss in param2..4) is not simulated
        return mavlink.MAV_MISSION_INVALID_PARAM1
    if item.command == DO_CHANGE_SPEED and not math.isfinite(item.param2):
        return mavlink.MAV_MISSION_INVALID_PARAM2
    return mavlink.MAV_MISSION_ACCEPTED


def mission_checksum(items: list[MissionItem]) -> int:
    """CRC32 of the items' wire fields: identifies a stored mission (in events and the API)."""
    crc = 0
    for it in items:
        crc = zlib.crc32(repr((it.frame, it.command, it.autocontinue, it.param1, it.param2,
                               it.param3, it.param4, it.x_int(), it.y_int(), it.z)).encode(), crc)
    return crc


class MissionStore:
    """One stored item list (a mission, a fence or the rally points)."""

    def __init__(self):
        self.items: list[MissionItem] = []

    def replace(self, items: list[MissionItem]) -> None:
        self.items = [replace(it, seq=i) for i, it in enumerate(items)]

    def clear(self) -> None:
        self.replace([])

    def __len__(self) -> int:
        return len(self.items)


@dataclass(frozen=True)
class MissionKind:
    """One stored ``mission_type`` besides MISSION: where it is stored, how an item and the
    whole list are validated, and who is told when it changes.

    ``validate(item)`` returns the MAV_MISSION_RESULT for one item; ``validate_all(items)``
    the result for the complete list; ``on_replaced()`` runs after an accepted upload or a clear.
    """

    name: str
    store: MissionStore
    validate: Callable[[MissionItem], int]
    validate_all: Callable[[list], int] = lambda items: mavlink.MAV_MISSION_ACCEPTED
    on_replaced: Callable[[], None] = lambda: None


@dataclass(frozen=True)
class Partner:
    """Who a transfer is with: the link (equal only to itself) and the client's system and
    component ids."""

    link: object
    system: int
    component: int


@dataclass
class _Upload:
    partner: Partner
    count: int
    items: list
    mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION
    use_int: bool = True
    last_request: float = 0.0
    retries: int = 0


@dataclass(frozen=True)
class TransferSettings:
    request_timeout: float = 0.5  # s (wall) without the requested item before re-requesting
    max_retries: int = 5  # re-requests of one item before the upload is cancelled
    repeat_ack_window: float = 5.0  # s (wall) in which a repeated final item is acknowledged again

    def __post_init__(self):
        if not (self.request_timeout > 0 and math.isfinite(self.request_timeout)):
            raise ValueError(f"mission request_timeout must be > 0 s, got {self.request_timeout!r}")
        if not (isinstance(self.max_retries, int) and self.max_retries >= 0):
            raise ValueError(f"mission max_retries must be an integer >= 0, got {self.max_retries!r}")


class MissionProtocol:
    """The vehicle side of the mission protocol over any number of links.

    ``store`` holds the mission; ``home_item()`` gives the ArduPilot seq-0 home item (None for
    PX4); ``on_replaced()`` is called after an accepted mission upload or a clear;
    ``on_set_current(seq) -> bool`` handles MISSION_SET_CURRENT; ``current_message()`` builds the
    MISSION_CURRENT reply; ``log(kind, **detail)`` records protocol events; ``kinds`` are the
    other stored mission types.
    """

    def __init__(self, store: MissionStore, *, settings: TransferSettings,
                 home_item: Callable[[], MissionItem | None], on_replaced: Callable[[], None],
                 on_set_current: Callable[[int], bool], current_message: Callable[[], object],
                 log: Callable[..., None], kinds: dict[int, MissionKind]):
        self.kinds: dict[int, MissionKind] = {
            mavlink.MAV_MISSION_TYPE_MISSION: MissionKind("mission", store, validate_item,
                                                          on_replaced=on_replaced),
            **kinds}
        self.settings = settings
        self.home_item = home_item
        self.on_set_current = on_set_current
        self.current_message = current_message
        self.log = log
        self._upload: _Upload | None = None
        self._last_done: tuple[Partner, int, float] | None = None  # partner, count, wall time
        self.uploads_cancelled = 0

    # ------------------------------------------------------------------ helpers
    def _ack(self, partner: Partner, result: int, mission_type: int) -> None:
        partner.link.send(mavlink.MAVLink_mission_ack_message(
            partner.system, partner.component, result, mission_type))

    def _request(self, up: _Upload, seq: int, now: float) -> None:
        cls = mavlink.MAVLink_mission_request_int_message if up.use_int else mavlink.MAVLink_mission_request_message
        up.partner.link.send(cls(up.partner.system, up.partner.component, seq, up.mission_type))
        up.last_request = now

    def stored_items_for_download(self, mission_type: int = mavlink.MAV_MISSION_TYPE_MISSION) -> list[MissionItem]:
        kind = self.kinds.get(mission_type)
        if kind is None:
            return []
        items = list(kind.store.items)
        if mission_type != mavlink.MAV_MISSION_TYPE_MISSION:
            return items
        home = self.home_item()
        if home is not None:
            items[:1] = [home]  # seq 0 is the current home, stored or not
        return items

    # ------------------------------------------------------------------ dispatch
    def routes(self) -> dict[int, Route]:
        """The mission-protocol messages; each handler is told who the transfer is with."""
        m = mavlink
        handlers = {m.MAVLINK_MSG_ID_MISSION_COUNT: self._on_mission_count,
                    m.MAVLINK_MSG_ID_MISSION_ITEM_INT: self._on_mission_item,
                    m.MAVLINK_MSG_ID_MISSION_ITEM: self._on_mission_item,
                    m.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_mission_request_list,
                    m.MAVLINK_MSG_ID_MISSION_REQUEST_INT: partial(self._on_mission_request, use_int=True),
                    m.MAVLINK_MSG_ID_MISSION_REQUEST: partial(self._on_mission_request, use_int=False),
                    m.MAVLINK_MSG_ID_MISSION_ACK: self._on_mission_ack,
                    m.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._on_mission_clear_all,
                    m.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_mission_set_current}
        return {msg_id: Route(_with_partner(handler)) for msg_id, handler in handlers.items()}

    def poll(self, now: float) -> None:
        """Re-request or give up on a stalled upload (call often)."""
        up = self._upload
        if up is None or now - up.last_request < self.settings.request_timeout:
            return
        if up.retries >= self.settings.max_retries:
            self._upload = None
            self.uploads_cancelled += 1
            # logged before the ack goes out, so that whoever reads the ack finds the event
            self.log("mission_upload_timeout", expected_seq=len(up.items), count=up.count,
                     mission_type=up.mission_type)
            self._ack(up.partner, mavlink.MAV_MISSION_OPERATION_CANCELLED, up.mission_type)
            return
        up.retries += 1
        self._request(up, len(up.items), now)

    # ------------------------------------------------------------------ upload
    def _on_mission_count(self, msg, partner: Partner, now: float) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        count = int(msg.count)
        kind = self.kinds.get(mission_type)
        if kind is None:
            result = mavlink.MAV_MISSION_UNSUPPORTED if count > 0 else mavlink.MAV_MISSION_ACCEPTED
            self.log("mission_type_refused", mission_type=mission_type, count=count)
            self._ack(partner, result, mission_type)
            return
        up = self._upload
        if up is not None and up.partner != partner:
            self._ack(partner, mavlink.MAV_MISSION_DENIED, mission_type)  # busy with another client
            return
        if count > MAX_ITEMS:
            self._upload = None
            self._ack(partner, mavlink.MAV_MISSION_NO_SPACE, mission_type)
            return
        if count == 0:
            self._upload = None
            kind.store.clear()
            self.log(f"{kind.name}_cleared", by="count0")
            self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)
            kind.on_replaced()
            return
        # A (repeated) count restarts the transfer: our first request may have been lost.
        self._upload = _Upload(partner, count, [], mission_type)
        self._request(self._upload, 0, now)

    def _on_mission_item(self, msg, partner: Partner, now: float) -> None:
        """MISSION_ITEM_INT or the float MISSION_ITEM (then the next request is the float one)."""
        item = MissionItem.from_message(msg)
        up = self._upload
        if up is None or up.partner != partner:
            done = self._last_done
            if done is not None and done[0] == partner \
                    and item.seq == done[1] - 1 and now - done[2] <= self.settings.repeat_ack_window:
                self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, item.mission_type)  # our ACK was lost
            return
        if item.mission_type != up.mission_type:
            self._upload = None
            self._ack(partner, mavlink.MAV_MISSION_INVALID, item.mission_type)
            return
        kind = self.kinds[up.mission_type]
        expected = len(up.items)
        up.use_int = item.int_form
        if item.seq != expected:
            if item.seq > expected or item.seq >= up.count:
                self._request(up, expected, now)  # a gap: ask again for the one we need
            return  # a duplicate of one we have: ignore
        result = kind.validate(item)
        home_seq0 = up.mission_type == mavlink.MAV_MISSION_TYPE_MISSION and self.home_item() is not None \
            and item.seq == 0
        if result != mavlink.MAV_MISSION_ACCEPTED and not home_seq0:
            self._refuse(up, partner, item, result)
            return
        up.items.append(item)
        up.retries = 0
        if len(up.items) < up.count:
            self._request(up, len(up.items), now)
            return
        result = kind.validate_all(up.items)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            self._refuse(up, partner, item, result)
            return
        self._upload = None
        kind.store.replace(up.items)
        self._last_done = (partner, up.count, now)
        self.log(f"{kind.name}_uploaded", count=up.count, checksum=mission_checksum(kind.store.items))
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, up.mission_type)
        kind.on_replaced()

    def _refuse(self, up: _Upload, partner: Partner, item: MissionItem, result: int) -> None:
        """End an upload with the vehicle's error for ``item`` (the stored list is kept)."""
        self._upload = None
        self.uploads_cancelled += 1
        self.log(f"{self.kinds[up.mission_type].name}_item_rejected", seq=item.seq, command=item.command,
                 frame=item.frame, result=int(result))
        self._ack(partner, result, up.mission_type)

    # ------------------------------------------------------------------ download
    def _on_mission_request_list(self, msg, partner: Partner, now: float) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        count = len(self.stored_items_for_download(mission_type))
        partner.link.send(mavlink.MAVLink_mission_count_message(
            partner.system, partner.component, count, mission_type))

    def _on_mission_request(self, msg, partner: Partner, now: float, use_int: bool) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        items = self.stored_items_for_download(mission_type)
        seq = int(msg.seq)
        if not 0 <= seq < len(items):
            self._ack(partner, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        item = items[seq]
        build = item.as_int_message if use_int else item.as_float_message
        partner.link.send(build(partner.system, partner.component, seq))

    def _on_mission_ack(self, msg, partner: Partner, now: float) -> None:
        up = self._upload
        if up is not None and up.partner == partner \
                and int(msg.type) != mavlink.MAV_MISSION_ACCEPTED:
            self._upload = None  # the client cancelled its upload
            self.uploads_cancelled += 1
            self.log("mission_upload_cancelled_by_client", result=int(msg.type))

    # ------------------------------------------------------------------ clear / current
    def _on_mission_clear_all(self, msg, partner: Partner, now: float) -> None:
        mission_type = int(getattr(msg, "mission_type", 0))
        for stored_type, kind in self.kinds.items():
            if mission_type in (stored_type, mavlink.MAV_MISSION_TYPE_ALL):
                self._upload = None
                kind.store.clear()
                self.log(f"{kind.name}_cleared", by="clear_all")
                kind.on_replaced()
        self._ack(partner, mavlink.MAV_MISSION_ACCEPTED, mission_type)

    def _on_mission_set_current(self, msg, partner: Partner, now: float) -> None:
        if not self.on_set_current(int(msg.seq)):
            self.log("mission_set_current_refused", seq=int(msg.seq))
        partner.link.send(self.current_message())


def _with_partner(handler: Callable) -> Callable:
    """A route handler (msg, link, now) calling ``handler(msg, partner, now)``."""
    return lambda msg, link, now: handler(msg, Partner(link, msg.get_srcSystem(), msg.get_srcComponent()), now)


def home_mission_item(origin: Origin, home_lat: float, home_lon: float) -> MissionItem:
    """ArduPilot's seq-0 home item: NAV_WAYPOINT at home, frame GLOBAL, altitude AMSL."""
    return MissionItem(0, mavlink.MAV_FRAME_GLOBAL, NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                       deg_e7(home_lat), deg_e7(home_lon), float(origin.alt))
