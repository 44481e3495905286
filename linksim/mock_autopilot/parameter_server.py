"""A minimal parameter protocol (PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET ->
PARAM_VALUE) over the settings the mock really uses, named as each flavour names them.

Setting a parameter changes the running vehicle (cruise speed, limits, timeouts, ...). An
unknown name gets no answer (the client times out, as with real firmware); a read-only
parameter or a value out of range is answered with the unchanged value, which is how the
protocol says "not set". Integer parameters travel in the float field bit-for-bit on PX4
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE) and as a C cast on ArduPilot
(PARAM_ENCODE_C_CAST), matching what each firmware announces and what MAVSDK expects.

Units: PX4 parameters are SI (m, m/s, s); ArduPilot's are in cm, cm/s, cm/s² as in ArduCopter.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass
from typing import Callable

from linksim.mavproto.dialect import mavlink
from linksim.mavproto.modes import Flavor
from linksim.mock_autopilot.routing import Route

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: its wire name and type, the live setting it maps to and its scale.

    ``owner`` names the live object (``nav``, ``limits``, ``failsafe``, ``fence``, ``fixed``) and
    ``field`` its attribute; the wire value is ``setting / scale``. ``writable`` False: read-only;
    ``allowed``: the only values a set accepts (None: any in range).
    """

    name: str
    type: int
    owner: str
    field: str
    scale: float = 1.0
    minimum: float = -math.inf
    maximum: float = math.inf
    writable: bool = True
    allowed: tuple | None = None


def _px4_specs() -> list[ParamSpec]:
    return [
        ParamSpec("MIS_TAKEOFF_ALT", REAL32, "nav", "takeoff_alt", minimum=0.5, maximum=1000),
        ParamSpec("MPC_XY_CRUISE", REAL32, "nav", "cruise_speed", minimum=0.1, maximum=200),
        ParamSpec("MPC_XY_VEL_MAX", REAL32, "limits", "v_max", minimum=0.1, maximum=200),
        ParamSpec("MPC_ACC_HOR", REAL32, "limits", "a_max", minimum=0.1, maximum=50),
        ParamSpec("MPC_Z_VEL_MAX_UP", REAL32, "limits", "climb_rate", minimum=0.1, maximum=50),
        ParamSpec("MPC_Z_VEL_MAX_DN", REAL32, "limits", "descent_rate", minimum=0.1, maximum=50),
        ParamSpec("MPC_LAND_SPEED", REAL32, "limits", "land_speed", minimum=0.1, maximum=10),
        ParamSpec("NAV_ACC_RAD", REAL32, "nav", "acceptance_radius", minimum=0.05, maximum=200),
        ParamSpec("NAV_MC_ALT_RAD", REAL32, "nav", "alt_acceptance", minimum=0.05, maximum=50),
        ParamSpec("RTL_RETURN_ALT", REAL32, "nav", "rtl_alt", minimum=0.5, maximum=1000),
        ParamSpec("COM_DISARM_LAND", REAL32, "nav", "land_disarm_delay", minimum=0.0, maximum=60),
        ParamSpec("COM_DL_LOSS_T", REAL32, "failsafe", "gcs_timeout", minimum=0.1, maximum=300),
        ParamSpec("COM_OF_LOSS_T", REAL32, "failsafe", "offboard_timeout", minimum=0.05, maximum=60),
        ParamSpec("NAV_DLL_ACT", INT32, "failsafe", "gcs_action_code", writable=False),
        # 4 (flight termination) stays behind PX4's circuit breaker
        ParamSpec("GF_ACTION", INT32, "fence", "action_code", allowed=(0, 1, 2, 3, 5)),
        ParamSpec("MAV_SYS_ID", INT32, "fixed", "system_id", writable=False),
        ParamSpec("SYS_AUTOSTART", INT32, "fixed", "autostart", writable=False),
    ]


def _ardupilot_specs() -> list[ParamSpec]:
    return [
        ParamSpec("PILOT_TKOFF_ALT", REAL32, "nav", "takeoff_alt", scale=0.01, minimum=50, maximum=100000),
        ParamSpec("WPNAV_SPEED", REAL32, "nav", "cruise_speed", scale=0.01, minimum=10, maximum=20000),
        ParamSpec("WPNAV_ACCEL", REAL32, "limits", "a_max", scale=0.01, minimum=10, maximum=5000),
        ParamSpec("WPNAV_SPEED_UP", REAL32, "limits", "climb_rate", scale=0.01, minimum=10, maximum=5000),
        ParamSpec("WPNAV_SPEED_DN", REAL32, "limits", "descent_rate", scale=0.01, minimum=10, maximum=5000),
        ParamSpec("LAND_SPEED", REAL32, "limits", "land_speed", scale=0.01, minimum=10, maximum=1000),
        ParamSpec("WPNAV_RADIUS", REAL32, "nav", "acceptance_radius", scale=0.01, minimum=5, maximum=100000),
        ParamSpec("RTL_ALT", REAL32, "nav", "rtl_alt", scale=0.01, minimum=50, maximum=100000),
        ParamSpec("DISARM_DELAY", REAL32, "nav", "land_disarm_delay", minimum=0, maximum=127),
        ParamSpec("FS_GCS_ENABLE", INT32, "failsafe", "gcs_action_code", writable=False),
        ParamSpec("FS_GCS_TIMEOUT", REAL32, "failsafe", "gcs_timeout", minimum=0.1, maximum=300),
        ParamSpec("GUID_TIMEOUT", REAL32, "failsafe", "offboard_timeout", minimum=0.05, maximum=60),
        ParamSpec("FENCE_ENABLE", INT32, "fence", "enable", minimum=0, maximum=1),
        ParamSpec("FENCE_ACTION", INT32, "fence", "action_code", minimum=0, maximum=5),
        ParamSpec("FENCE_TYPE", INT32, "fence", "fence_type", minimum=0, maximum=15),
        ParamSpec("FENCE_RADIUS", REAL32, "fence", "radius_m", minimum=30, maximum=10000),
        ParamSpec("FENCE_ALT_MAX", REAL32, "fence", "alt_max_m", minimum=10, maximum=1000),
        ParamSpec("RALLY_INCL_HOME", INT32, "fence", "rally_include_home", minimum=0, maximum=1),
        ParamSpec("RALLY_LIMIT_KM", REAL32, "fence", "rally_limit_km", minimum=0, maximum=100),
        ParamSpec("SYSID_THISMAV", INT32, "fixed", "system_id", writable=False),
        ParamSpec("SIM_SPEEDUP", REAL32, "fixed", "speedup", writable=False),
    ]


def encode_value(value: float, ptype: int, flavor: Flavor) -> float:
    """The float PARAM_VALUE.param_value carrying ``value`` of type ``ptype``."""
    if ptype == REAL32:
        return float(value)
    if flavor is Flavor.PX4:
        return struct.unpack("<f", struct.pack("<i", int(value)))[0]
    return float(int(value))


def decode_value(raw: float, ptype: int, flavor: Flavor) -> float:
    """Inverse of :func:`encode_value` for a PARAM_SET."""
    if ptype == REAL32:
        return float(raw)
    if flavor is Flavor.PX4:
        return float(struct.unpack("<i", struct.pack("<f", float(raw)))[0])
    return float(int(raw)) if math.isfinite(raw) else math.nan


class ParameterServer:
    """Answers the parameter protocol from live objects.

    ``owners`` maps owner names to objects; ``limits`` is handled specially because
    :class:`~linksim.mock_autopilot.vehicle.VehicleLimits` is frozen: a set replaces it on
    ``owners["vehicle"]``.
    """

    def __init__(self, flavor: Flavor, owners: dict, *, on_set: Callable[[str, float], None] = lambda n, v: None):
        self.flavor = Flavor(flavor)
        self.specs = _px4_specs() if self.flavor is Flavor.PX4 else _ardupilot_specs()
        self._index = {spec.name: i for i, spec in enumerate(self.specs)}
        self.owners = owners
        self.on_set = on_set

    # ------------------------------------------------------------------ values
    def _owner(self, spec: ParamSpec):
        if spec.owner == "limits":
            return self.owners["vehicle"].limits
        return self.owners[spec.owner]

    def get(self, name: str) -> float:
        """The parameter's wire value (in the flavour's units)."""
        spec = self.specs[self._index[name]]
        return getattr(self._owner(spec), spec.field) / spec.scale

    def set(self, name: str, wire_value: float) -> bool:
        """Set from a wire value; False (unchanged) if read-only, not finite or out of range."""
        spec = self.specs[self._index[name]]
        if not spec.writable or not math.isfinite(wire_value) \
                or not spec.minimum <= wire_value <= spec.maximum \
                or (spec.allowed is not None and wire_value not in spec.allowed):
            return False
        value = wire_value * spec.scale
        if spec.type == INT32:
            value = int(value)  # integer settings stay integers (bitmasks, enums)
        if spec.owner == "limits":
            vehicle = self.owners["vehicle"]
            vehicle.limits = dataclasses.replace(vehicle.limits, **{spec.field: value})
        else:
            setattr(self.owners[spec.owner], spec.field, value)
        self.on_set(name, value)
        return True

    def names(self) -> list[str]:
        return [spec.name for spec in self.specs]

    # ------------------------------------------------------------------ protocol
    def _value_message(self, index: int):
        spec = self.specs[index]
        value = encode_value(self.get(spec.name), spec.type, self.flavor)
        return mavlink.MAVLink_param_value_message(spec.name.encode(), value, spec.type,
                                                   len(self.specs), index)

    def routes(self) -> dict[int, Route]:
        return {mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: Route(self._on_request_list),
                mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ: Route(self._on_request_read),
                mavlink.MAVLINK_MSG_ID_PARAM_SET: Route(self._on_set)}

    def _on_request_list(self, msg, link, now: float) -> None:
        for i in range(len(self.specs)):
            link.send(self._value_message(i))

    def _on_request_read(self, msg, link, now: float) -> None:
        index = int(msg.param_index)
        if index < 0:
            index = self._index.get(_param_name(msg.param_id), -1)
        if 0 <= index < len(self.specs):
            link.send(self._value_message(index))

    def _on_set(self, msg, link, now: float) -> None:
        name = _param_name(msg.param_id)
        index = self._index.get(name)
        if index is None:
            return  # unknown: no answer, as firmware does
        spec = self.specs[index]
        self.set(name, decode_value(float(msg.param_value), spec.type, self.flavor))
        link.send(self._value_message(index))


def _param_name(raw) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.split(b"\x00", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0].strip()
