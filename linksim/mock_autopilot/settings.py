"""What a mock autopilot run is configured with, and the bounds every setting must keep.

A bad setting raises :class:`ValueError` with one line, ``autopilot setting 'NAME' WHY, got
VALUE``, which the CLI prints as it is (``python -m linksim autopilot``). The limits shared with
the bridge, which checks them before it starts a mock, are in :mod:`linksim.mavproto.limits`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from foundation.validation import sign_problem
from linksim.mavproto.limits import MAX_ALTITUDE, MAX_SPEEDUP
from linksim.mavproto.local_frame import PX4_SITL_HOME, Origin
from linksim.mavproto.modes import Flavor
from linksim.mock_autopilot.links import PEER_TIMEOUT_S
from linksim.mock_autopilot.mission_server import TransferSettings
from linksim.mock_autopilot.power import DEFAULT_POWER, PowerModel
from linksim.mock_autopilot.vehicle import Battery, Environment, VehicleLimits

#: Where PX4 SITL sends: the offboard API port (MAVSDK, MAVROS) and the ground-station port.
PX4_SITL_URLS = ("udpout:127.0.0.1:14540", "udpout:127.0.0.1:14550")

#: Settings that must be finite numbers > 0, and those that must be finite numbers >= 0.
POSITIVE = ("speedup", "physics_dt", "cruise_speed", "takeoff_alt", "gcs_timeout",
            "offboard_timeout", "acceptance_radius", "peer_timeout")
NON_NEGATIVE = ("failsafe_hold", "land_disarm_delay")
#: Upper bounds (setting, bound, unit in the message); an unset (None) setting is not checked.
AT_MOST = (("speedup", MAX_SPEEDUP, ""), ("takeoff_alt", MAX_ALTITUDE, " m"), ("rtl_alt", MAX_ALTITUDE, " m"))


@dataclass(frozen=True)
class AutopilotSettings:
    """Everything a mock autopilot run is configured with. SI units; times in s.

    ``urls`` require signing when ``signing_key`` is set; ``unsigned_urls`` always accept
    unsigned frames (for clients without signing support). Both empty: :data:`PX4_SITL_URLS`.
    """

    flavor: str = "px4"
    urls: tuple = ()
    unsigned_urls: tuple = ()
    speedup: float = 1.0
    seed: int = 0
    origin: Origin = PX4_SITL_HOME
    signing_key: bytes | None = None
    system_id: int = 1
    limits: VehicleLimits = VehicleLimits()
    environment: Environment = Environment()
    battery: Battery = Battery()
    propulsion: PowerModel = DEFAULT_POWER  # power(airspeed) -> W, passed in (see .power)
    cruise_speed: float = 10.0  # m/s
    takeoff_alt: float = 75.0  # m above home (the scenario's H)
    rtl_alt: float | None = None  # m above home; None: takeoff_alt
    acceptance_radius: float = 2.0  # m
    land_disarm_delay: float = 2.0  # s (sim)
    gcs_timeout: float = 5.0  # s (wall) without a GCS heartbeat before the link-loss failsafe
    failsafe_hold: float = 5.0  # s (sim) of HOLD before the link-loss RTL
    offboard_timeout: float = 1.0  # s (wall) without a setpoint before the offboard failsafe
    peer_timeout: float = PEER_TIMEOUT_S  # s (wall) of silence after which a udpin peer is forgotten
    mission: TransferSettings = TransferSettings()
    physics_dt: float = 0.02  # s (sim)
    events_path: str | None = None  # JSON-lines event log

    def __post_init__(self):
        if self.flavor not in (Flavor.PX4.value, Flavor.ARDUPILOT.value):
            _bad("flavor", self.flavor, "must be 'px4' or 'ardupilot'")
        object.__setattr__(self, "flavor", Flavor(self.flavor).value)
        object.__setattr__(self, "urls", tuple(self.urls))
        object.__setattr__(self, "unsigned_urls", tuple(self.unsigned_urls))
        self._check_numbers()
        if self.signing_key is not None and len(self.signing_key) != 32:
            _bad("signing_key", f"{len(self.signing_key)} bytes", "must be 32 bytes")
        if not (isinstance(self.system_id, int) and 1 <= self.system_id <= 250):
            _bad("system_id", self.system_id, "must be an integer in 1..250")
        if not isinstance(self.seed, int):
            _bad("seed", self.seed, "must be an integer")

    def _check_numbers(self) -> None:
        """The numeric bounds, in the order their messages take precedence."""
        self._check_signs(POSITIVE, allow_zero=False)
        for name, bound, unit in AT_MOST:
            value = getattr(self, name)
            if value is not None and value > bound:
                _bad(name, value, f"must be at most {bound:g}{unit}")
        self._check_signs(NON_NEGATIVE, allow_zero=True)
        if self.rtl_alt is not None and not (math.isfinite(self.rtl_alt) and self.rtl_alt > 0):
            _bad("rtl_alt", self.rtl_alt, "must be a positive number")

    def _check_signs(self, names: tuple, allow_zero: bool) -> None:
        for name in names:
            problem = sign_problem(getattr(self, name), allow_zero)
            if problem is not None:
                _bad(name, getattr(self, name), problem)

    @property
    def all_urls(self) -> tuple:
        if not self.urls and not self.unsigned_urls:
            return PX4_SITL_URLS
        return self.urls + self.unsigned_urls


def _bad(name, value, why):
    raise ValueError(f"autopilot setting '{name}' {why}, got {value!r}")
