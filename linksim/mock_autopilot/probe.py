"""Read-only views of a mock autopilot for tests, benchmarks and the CLI's final line: a
consistent vehicle snapshot, the event log, executed mission commands, the stored mission,
signing and link counters, and waiting for a condition. The vehicle itself never reads them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from linksim.mavproto.local_frame import global_from_ned
from linksim.mavproto.mission_items import MissionItem
from linksim.mock_autopilot.event_log import Event
from linksim.mock_autopilot.navigator import ExecutedCommand
from linksim.mock_autopilot.signing import SigningCounters
from linksim.mock_autopilot.vehicle import NedState

if TYPE_CHECKING:
    from linksim.mock_autopilot.autopilot import MockAutopilot


@dataclass(frozen=True, kw_only=True)
class VehicleSnapshot(NedState):
    """A consistent copy of the vehicle state (SI units; NED position and ground velocity from
    the origin, as :class:`~linksim.mock_autopilot.vehicle.NedState`)."""

    sim_time: float
    armed: bool
    landed: bool
    mode: str
    custom_mode: int
    behaviour: str
    lat: float
    lon: float
    energy_j: float
    mission_current: int
    mission_state: int
    mission_count: int
    sim_lag: float  # s the simulated clock is behind its target (0 when keeping up)


class AutopilotProbe:
    """Thread-safe reads of one :class:`~linksim.mock_autopilot.autopilot.MockAutopilot`."""

    def __init__(self, autopilot: MockAutopilot):
        self.autopilot = autopilot

    def snapshot(self) -> VehicleSnapshot:
        """A consistent copy of the vehicle state."""
        ap = self.autopilot
        with ap.lock:
            v, nav = ap.vehicle, ap.nav
            lat, lon = global_from_ned(v.north, v.east, ap.origin)
            return VehicleSnapshot(
                sim_time=v.t, armed=v.armed, landed=v.landed, mode=nav.mode.name,
                custom_mode=nav.mode.custom_mode, behaviour=nav.mode.behaviour.value,
                north=v.north, east=v.east, down=v.down, vn=v.ground_vn, ve=v.ground_ve, vd=v.vd,
                lat=lat, lon=lon, energy_j=v.energy_j,
                mission_current=nav.current, mission_state=nav.mission_state,
                mission_count=nav.mission_count, sim_lag=ap.sim_lag)

    def events(self, kind: str | None = None) -> list[Event]:
        """Recorded events (all, or of one kind)."""
        return self.autopilot.event_log.events(kind)

    def executed_commands(self) -> list[ExecutedCommand]:
        """Immediate mission items executed so far (DO_CHANGE_SPEED, MAV_CMD_USER_1..5)."""
        with self.autopilot.lock:
            return list(self.autopilot.nav.executed)

    def mission_items(self) -> list[MissionItem]:
        with self.autopilot.lock:
            return list(self.autopilot.store.items)

    def signing_counters(self, link_index: int | None = None) -> SigningCounters:
        """Signing verdict counts of one link (1-based, as in ``links``) or of all links."""
        ap = self.autopilot
        with ap.lock:
            links = ap.open_links if link_index is None else [ap.open_links[link_index - 1]]
            return sum((link.stats.signing for link in links), SigningCounters())

    def link_stats(self) -> list[dict]:
        with self.autopilot.lock:
            return [dict(link.stats.to_dict(), url=link.url) for link in self.autopilot.open_links]

    def wait_until(self, predicate: Callable[[VehicleSnapshot], bool], timeout: float,
                   poll: float = 0.01) -> VehicleSnapshot:
        """Wait (wall ``timeout`` s) until ``predicate(snapshot)``; raises TimeoutError."""
        deadline = time.monotonic() + timeout
        while True:
            snap = self.snapshot()
            if predicate(snap):
                return snap
            if self.autopilot.error is not None:
                raise RuntimeError(f"mock autopilot loop failed: {self.autopilot.error!r}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"condition not reached within {timeout} s; last state {snap}")
            time.sleep(poll)
