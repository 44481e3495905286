"""The offboard service: streamed position setpoints with velocity feed-forward (PX4 OFFBOARD,
ArduCopter GUIDED), sent on the slot clock by :mod:`linksim.flight.procedures`."""

from __future__ import annotations

from linksim.flight.bridge.connection import AUTOPILOT_COMPONENT_ID, Connection
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import deg_e7

#: Position and velocity are set; acceleration, yaw and yaw rate ignored.
POSITION_TYPE_MASK = (mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
                      | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE | mavlink.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                      | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


class OffboardService(Connection):
    """Setpoints for a vehicle in offboard mode."""

    def send_position_target(self, lat_deg: float, lon_deg: float, rel_alt: float,
                             v_north: float, v_east: float, v_down: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT: position (GLOBAL_RELATIVE_ALT_INT) + velocity feed-forward."""
        self.send("set_position_target_global_int_send", int(self.now() * 1000) & 0xFFFFFFFF,
                  self.target_system, AUTOPILOT_COMPONENT_ID,
                  mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_TYPE_MASK,
                  deg_e7(lat_deg), deg_e7(lon_deg), float(rel_alt),
                  float(v_north), float(v_east), float(v_down), 0.0, 0.0, 0.0, 0.0, 0.0)
