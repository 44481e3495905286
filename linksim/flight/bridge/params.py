"""The parameter service: set a vehicle parameter and read back what it took (PARAM_SET ->
PARAM_VALUE), in each flavour's encoding of integer parameters (PX4 bytewise, ArduPilot as a
C cast; what AUTOPILOT_VERSION's capabilities announce)."""

from __future__ import annotations

import struct
import time

from linksim.flight.bridge.connection import AUTOPILOT_COMPONENT_ID, BridgeError, Connection
from linksim.mavproto.dialect import mavlink

INT32, REAL32 = mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_REAL32


def _name(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


class ParamService(Connection):
    """Parameter writes, confirmed by the vehicle's PARAM_VALUE."""

    def _encode(self, value: float, ptype: int) -> float:
        if ptype == INT32 and self.flavor == "px4":
            return struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return float(value)

    def _decode(self, raw: float, ptype: int) -> float:
        if ptype == INT32 and self.flavor == "px4":
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)

    def set_param(self, name: str, value: float, ptype: int = INT32) -> float:
        """Set ``name`` and return the value the vehicle reports back (raises BridgeError when it
        does not answer within the command timeout, or keeps another value)."""
        got: dict = {}

        def on_msg(msg):
            if msg.get_type() == "PARAM_VALUE" and _name(msg.param_id) == name:
                got["value"] = self._decode(msg.param_value, msg.param_type)

        self.add_listener(on_msg)
        try:
            deadline = time.monotonic() + self.command_timeout_s
            while "value" not in got:
                self.send("param_set_send", self.target_system, AUTOPILOT_COMPONENT_ID, name.encode(),
                          self._encode(value, ptype), ptype)
                resend = time.monotonic() + min(0.5, self.command_timeout_s / 4)
                while "value" not in got and time.monotonic() < resend:
                    self.pump(wait_s=0.002)
                if "value" not in got and time.monotonic() > deadline:
                    raise BridgeError(f"parameter {name} not confirmed within {self.command_timeout_s:g} s")
        finally:
            self.remove_listener(on_msg)
        if got["value"] != float(value):
            raise BridgeError(f"vehicle kept parameter {name} at {got['value']:g}, not {value:g}")
        return got["value"]
