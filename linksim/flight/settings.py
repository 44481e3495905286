"""Settings of a flight: where the autopilot is, how to fly, what to record, what to tolerate."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from linksim.flight.geodesy import DEFAULT_ORIGIN, PROJECTIONS, GeodeticOrigin
from linksim.flight.verification import FlightTolerances

MODES = ("mission", "offboard")
POSITION_SOURCES = ("GPS_RAW_INT", "GLOBAL_POSITION_INT")
FLAVORS = ("px4", "ardupilot")


class FlightSettingsError(ValueError):
    """A flight setting is invalid; ``str(err)`` is one line naming it."""


@dataclass(frozen=True)
class FlightSettings:
    """Everything :func:`linksim.flight.fly_plan` needs besides the plan.

    - ``autopilot``: a pymavlink connection string of a running autopilot (e.g.
      ``udpin:127.0.0.1:14540``, the port PX4 SITL sends to); None starts our own mock
      autopilot (:mod:`linksim.mavlink`) as a subprocess, stopped by PID when the flight ends.
    - ``flavor``: the own mock's firmware flavour (ignored with ``autopilot``: the vehicle's
      HEARTBEAT says what it is).
    - ``mode``: ``mission`` (upload a timed mission and let the vehicle fly it) or ``offboard``
      (stream SET_POSITION_TARGET_GLOBAL_INT setpoints on the slot clock).
    - ``speedup``: the own mock's simulated-clock rate (K times real time); with an external
      autopilot it is measured, not set.
    - ``seed``: the own mock's random seed (GPS noise, turbulence).
    - ``signing_key``: a file with the 32-byte MAVLink 2 signing key (32 raw bytes or 64 hex
      digits, :func:`linksim.mavlink.load_key`); the bridge signs everything it sends and the
      own mock is started with the same key (its link then rejects unsigned messages).
    - ``origin``, ``projection``: the plan frame (:class:`linksim.flight.geodesy.PlanFrame`).
    - ``gps_noise_h_m``, ``gps_noise_v_m``: position telemetry noise 1-σ (m); the own mock is
      started with it, and the Kalman filter's measurement noise is set to it.
    - ``accel_std``: the Kalman filter's white-noise acceleration σ_a, m/s².
    - ``telemetry_hz``: requested rate of GPS_RAW_INT and GLOBAL_POSITION_INT (vehicle-clock Hz).
    - ``position_source``: the message the Kalman filter reads, ``GPS_RAW_INT`` (raw noisy
      fixes) or ``GLOBAL_POSITION_INT`` (the autopilot's estimate).
    - ``setpoint_hz``: offboard setpoint rate (vehicle-clock Hz); ``offboard_final_hold_s``:
      how long the offboard reference holds q_F after the schedule; then it waits (at most
      ``offboard_settle_timeout_s`` of vehicle time) for the vehicle to rest over q_F and lands.
    - ``vehicle_accel_mps2``: the vehicle's horizontal acceleration limit (our mock is started
      with it; for another autopilot give its own, PX4's MPC_ACC_HOR_MAX is 5 by default). The
      offboard reference is shaped to ``reference_accel_fraction`` of it
      (:mod:`linksim.flight.reference`), leaving the rest to the vehicle's feedback.
    - ``runup_accel``, ``runup_margin``, ``transit_speed``, ``acceptance_radius_m``,
      ``runup_hold_s``: see :mod:`linksim.flight.mission_builder`.
    - ``tolerances``: :class:`linksim.flight.verification.FlightTolerances`.
    - ``tlog``, ``rrd``: output files (None: not written).
    - ``connect_timeout_s``, ``command_timeout_s``, ``mission_timeout_s``: wall-clock bounds on
      waiting for the vehicle, for one command or transfer step, and for a whole upload or
      download (``mission_item_timeout_s``: re-request a downloaded item after this long);
      ``flight_timeout_s``: a bound on the simulated flight time from arming to landed.
    - ``mock_args``: extra command-line arguments for the own mock (e.g. wind).
    """

    autopilot: str | None = None
    flavor: str = "px4"
    mode: str = "offboard"  # mission-mode guidance falls behind the slot clock on turning plans
    speedup: float = 1.0
    seed: int = 0
    signing_key: Path | None = None
    origin: GeodeticOrigin = DEFAULT_ORIGIN
    projection: str = "px4"
    gps_noise_h_m: float = 0.5
    gps_noise_v_m: float = 0.8
    accel_std: float = 3.0
    telemetry_hz: float = 20.0
    position_source: str = "GPS_RAW_INT"
    setpoint_hz: float = 10.0
    offboard_final_hold_s: float = 3.0
    offboard_settle_timeout_s: float = 30.0
    vehicle_accel_mps2: float = 5.0
    reference_accel_fraction: float = 0.8
    runup_accel: float = 3.0
    runup_margin: float = 1.5
    transit_speed: float = 10.0
    acceptance_radius_m: float = 0.5
    runup_hold_s: float = 2.0
    tolerances: FlightTolerances = field(default_factory=FlightTolerances)
    tlog: Path | None = None
    rrd: Path | None = None
    connect_timeout_s: float = 15.0
    command_timeout_s: float = 5.0
    mission_timeout_s: float = 60.0
    mission_item_timeout_s: float = 0.25
    flight_timeout_s: float = 1200.0
    mock_args: tuple[str, ...] = ()

    def __post_init__(self):
        if self.mode not in MODES:
            raise FlightSettingsError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.flavor not in FLAVORS:
            raise FlightSettingsError(f"flavor must be one of {FLAVORS}, got {self.flavor!r}")
        if self.projection not in PROJECTIONS:
            raise FlightSettingsError(f"projection must be one of {PROJECTIONS}, got {self.projection!r}")
        if self.position_source not in POSITION_SOURCES:
            raise FlightSettingsError(f"position_source must be one of {POSITION_SOURCES}, "
                                      f"got {self.position_source!r}")
        if self.autopilot is not None and not str(self.autopilot).strip():
            raise FlightSettingsError("autopilot: empty connection string")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise FlightSettingsError(f"seed must be an integer >= 0, got {self.seed!r}")
        positive = ("speedup", "accel_std", "telemetry_hz", "setpoint_hz", "runup_accel",
                "vehicle_accel_mps2", "reference_accel_fraction", "transit_speed",
                    "acceptance_radius_m", "connect_timeout_s", "command_timeout_s",
                    "mission_timeout_s", "mission_item_timeout_s", "flight_timeout_s")
        for name in positive:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise FlightSettingsError(f"{name} must be a finite number > 0, got {value!r}")
        for name in ("gps_noise_h_m", "gps_noise_v_m", "runup_hold_s", "offboard_final_hold_s",
                     "offboard_settle_timeout_s"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise FlightSettingsError(f"{name} must be a finite number >= 0, got {value!r}")
        if not self.runup_margin >= 1:
            raise FlightSettingsError(f"runup_margin must be >= 1, got {self.runup_margin!r}")
        if not isinstance(self.tolerances, FlightTolerances):
            raise FlightSettingsError("tolerances must be a FlightTolerances")
        for name in ("signing_key", "tlog", "rrd"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, Path(value))
        object.__setattr__(self, "mock_args", tuple(str(a) for a in self.mock_args))

    def as_dict(self) -> dict:
        """JSON-ready settings for the flight document (the signing key's path, never its bytes)."""
        out = asdict(self)
        out["origin"] = self.origin.as_list()
        out["tolerances"] = self.tolerances.as_dict()
        for name in ("signing_key", "tlog", "rrd"):
            out[name] = None if getattr(self, name) is None else str(getattr(self, name))
        out["mock_args"] = list(self.mock_args)
        return out
