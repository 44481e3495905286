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


#: Each flavour's parameters, one a row: wire name, type, the live setting (owner.field), scale
#: (wire value = setting / scale: ArduPilot's cm, cm/s, cm/s² are 0.01) and what a set accepts:
#: ``MIN..MAX``, ``read-only``, or ``one-of:A,B,...``. PX4's GF_ACTION leaves out 4 (flight
#: termination), which stays behind PX4's circuit breaker.
_TABLES = {
    Flavor.PX4: """
    MIS_TAKEOFF_ALT   REAL32  nav.takeoff_alt            1  0.5..1000
    MPC_XY_CRUISE     REAL32  nav.cruise_speed           1  0.1..200
    MPC_XY_VEL_MAX    REAL32  limits.v_max               1  0.1..200
    MPC_ACC_HOR       REAL32  limits.a_max               1  0.1..50
    MPC_Z_VEL_MAX_UP  REAL32  limits.climb_rate          1  0.1..50
    MPC_Z_VEL_MAX_DN  REAL32  limits.descent_rate        1  0.1..50
    MPC_LAND_SPEED    REAL32  limits.land_speed          1  0.1..10
    NAV_ACC_RAD       REAL32  nav.acceptance_radius      1  0.05..200
    NAV_MC_ALT_RAD    REAL32  nav.alt_acceptance         1  0.05..50
    RTL_RETURN_ALT    REAL32  nav.rtl_alt                1  0.5..1000
    COM_DISARM_LAND   REAL32  nav.land_disarm_delay      1  0..60
    COM_DL_LOSS_T     REAL32  failsafe.gcs_timeout       1  0.1..300
    COM_OF_LOSS_T     REAL32  failsafe.offboard_timeout  1  0.05..60
    NAV_DLL_ACT       INT32   failsafe.gcs_action_code   1  read-only
    GF_ACTION         INT32   fence.action_code          1  one-of:0,1,2,3,5
    MAV_SYS_ID        INT32   fixed.system_id            1  read-only
    SYS_AUTOSTART     INT32   fixed.autostart            1  read-only
    """,
    Flavor.ARDUPILOT: """
    PILOT_TKOFF_ALT   REAL32  nav.takeoff_alt            0.01  50..100000
    WPNAV_SPEED       REAL32  nav.cruise_speed           0.01  10..20000
    WPNAV_ACCEL       REAL32  limits.a_max               0.01  10..5000
    WPNAV_SPEED_UP    REAL32  limits.climb_rate          0.01  10..5000
    WPNAV_SPEED_DN    REAL32  limits.descent_rate        0.01  10..5000
    LAND_SPEED        REAL32  limits.land_speed          0.01  10..1000
    WPNAV_RADIUS      REAL32  nav.acceptance_radius      0.01  5..100000
    RTL_ALT           REAL32  nav.rtl_alt                0.01  50..100000
    DISARM_DELAY      REAL32  nav.land_disarm_delay      1     0..127
    FS_GCS_ENABLE     INT32   failsafe.gcs_action_code   1     read-only
    FS_GCS_TIMEOUT    REAL32  failsafe.gcs_timeout       1     0.1..300
    GUID_TIMEOUT      REAL32  failsafe.offboard_timeout  1     0.05..60
    FENCE_ENABLE      INT32   fence.enable               1     0..1
    FENCE_ACTION      INT32   fence.action_code          1     0..5
    FENCE_TYPE        INT32   fence.fence_type           1     0..15
    FENCE_RADIUS      REAL32  fence.radius_m             1     30..10000
    FENCE_ALT_MAX     REAL32  fence.alt_max_m            1     10..1000
    RALLY_INCL_HOME   INT32   fence.rally_include_home   1     0..1
    RALLY_LIMIT_KM    REAL32  fence.rally_limit_km       1     0..100
    SYSID_THISMAV     INT32   fixed.system_id            1     read-only
    SIM_SPEEDUP       REAL32  fixed.speedup              1     read-only
    """,
}


def parameter_specs(flavor: Flavor) -> list[ParamSpec]:
    """The parameters of ``flavor``, in the order PARAM_REQUEST_LIST sends them (:data:`_TABLES`)."""
    specs = []
    for row in _TABLES[Flavor(flavor)].strip().splitlines():
        name, ptype, setting, scale, accepts = row.split()
        owner, field = setting.split(".")
        spec = ParamSpec(name, {"REAL32": REAL32, "INT32": INT32}[ptype], owner, field, float(scale))
        if accepts == "read-only":
            spec = dataclasses.replace(spec, writable=False)
        elif accepts.startswith("one-of:"):
            spec = dataclasses.replace(spec, allowed=tuple(int(v) for v in accepts[len("one-of:"):].split(",")))
        else:
            low, high = accepts.split("..")
            spec = dataclasses.replace(spec, minimum=float(low), maximum=float(high))
        specs.append(spec)
    return specs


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
        self.specs = parameter_specs(self.flavor)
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
