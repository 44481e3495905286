"""The mock's failsafes: ground-station link loss (hold, then RTL) and the offboard setpoint
timeout's parameters.

- ground link lost: once a ground station (HEARTBEAT with type GCS) has been heard, no GCS
  heartbeat for ``gcs_timeout`` s of wall time while armed and in the air switches to HOLD;
  ``hold_time`` s of simulated time later, if no one changed the mode meanwhile, to RTL. A GCS
  heartbeat ends the failsafe state (the mode stays, as in PX4). The timeout judges a real link,
  so it runs on the wall clock; the hold before RTL is a flight decision, on simulated time.
- offboard/guided setpoint stream lost: :mod:`linksim.mock_autopilot.offboard_setpoints` (its timeout is
  ``offboard_timeout`` here, as the firmware's parameter).

Each failsafe is logged as an event (which also becomes a log line and a STATUSTEXT).
"""

from __future__ import annotations

from dataclasses import dataclass

from linksim.mavproto.dialect import mavlink
from linksim.mavproto.modes import Behaviour
from linksim.mock_autopilot.routing import Route


@dataclass
class FailsafeParameters:
    """Live failsafe settings (parameters change them)."""

    gcs_timeout: float
    offboard_timeout: float
    hold_time: float
    gcs_action_code: int


class GcsLinkFailsafe:
    """The ground-link watchdog. ``active`` is None, ``"gcs_hold"`` (holding, RTL pending),
    ``"gcs_rtl"`` or ``"gcs_overridden"`` (a mode command ended the pending escalation)."""

    def __init__(self, params: FailsafeParameters, vehicle, nav, record):
        self.params, self.vehicle, self.nav, self.record = params, vehicle, nav, record
        self.gcs_seen = False
        self.last_gcs_heartbeat = 0.0
        self.active: str | None = None
        self.hold_started: float | None = None

    def routes(self) -> dict[int, Route]:
        return {mavlink.MAVLINK_MSG_ID_HEARTBEAT: Route(self.heartbeat, to_component=False)}

    def heartbeat(self, msg, link, now: float) -> None:
        """A HEARTBEAT arrived (wall time ``now``); only a ground station's counts."""
        if msg.type != mavlink.MAV_TYPE_GCS:
            return
        self.last_gcs_heartbeat = now
        if not self.gcs_seen:
            self.gcs_seen = True
            self.record("gcs_seen", link=link.index, src=[msg.get_srcSystem(), msg.get_srcComponent()])
        if self.active is not None:
            self.active = None
            self.record("gcs_link_regained", link=link.index)

    def check_link(self, now: float) -> None:
        """Wall-clock check: switch to HOLD when the ground station has gone silent."""
        v = self.vehicle
        if (self.gcs_seen and self.active is None and v.armed and not v.landed
                and now - self.last_gcs_heartbeat > self.params.gcs_timeout):
            self.active = "gcs_hold"
            self.hold_started = v.t
            self.record("failsafe_gcs_link_lost", action="hold", timeout=self.params.gcs_timeout,
                        silent_for=round(now - self.last_gcs_heartbeat, 3))
            self.nav.switch(Behaviour.HOLD, "failsafe: ground link lost")

    def check_escalation(self) -> None:
        """Simulated-clock check, every physics step: RTL once the hold has lasted ``hold_time``."""
        if self.active == "gcs_hold" and self.vehicle.t - self.hold_started >= self.params.hold_time:
            self.active = "gcs_rtl"
            self.record("failsafe_gcs_rtl", action="rtl", held=self.params.hold_time)
            self.nav.switch(Behaviour.RTL, "failsafe: ground link lost")

    def mode_commanded(self) -> None:
        """A mode change by command ends a pending link-loss escalation."""
        if self.active == "gcs_hold":
            self.active = "gcs_overridden"
