"""The action service: arm and switch modes (in the vehicle's own mode encoding, from
the shared tables of :mod:`linksim.mavproto.modes`)."""

from __future__ import annotations

from linksim.flight.bridge.connection import Connection
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.modes import Behaviour, Flavor, ModeTable, do_set_mode_params

#: The bridge's mode requests and what the vehicle is to do in each.
BEHAVIOURS = {"mission": Behaviour.MISSION, "offboard": Behaviour.GUIDED,
              "guided": Behaviour.GUIDED, "land": Behaviour.LAND}


class ActionService(Connection):
    """Mode changes and arming."""

    def set_mode(self, behaviour: str, **retry) -> None:
        """``mission``, ``offboard``, ``land`` or ``guided`` in the vehicle's own encoding
        (``retry``: :meth:`command_ok`'s ``retries_when_rejected`` and ``before_retry``); a
        vehicle that is neither PX4 nor ArduPilot is sent PX4's encoding."""
        flavor = Flavor.ARDUPILOT if self.flavor == "ardupilot" else Flavor.PX4
        params = do_set_mode_params(flavor, BEHAVIOURS[behaviour])
        self.command_ok(mavlink.MAV_CMD_DO_SET_MODE, *params, what=f"enter {behaviour} mode",
                        **retry)

    @property
    def behaviour(self) -> Behaviour | None:
        """What the vehicle's current mode (HEARTBEAT) does; None for a mode of neither table."""
        if self.flavor not in ("px4", "ardupilot"):
            return None
        mode = ModeTable(Flavor(self.flavor)).from_custom_mode(self.custom_mode)
        return None if mode is None else mode.behaviour

    def arm(self) -> None:
        """Arm and wait until HEARTBEAT says so (a flight ends disarmed by the vehicle itself)."""
        self.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, what="arm")
        self.wait_until(lambda: self.armed, self.command_timeout_s, "the armed flag in HEARTBEAT")
