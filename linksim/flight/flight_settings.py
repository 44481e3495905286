"""Settings of a flight: where the autopilot is, how to fly, what to record, what to tolerate
(:class:`FlightTolerances`, the limits of the checks in :mod:`linksim.flight.verification`)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from linksim.flight.geodesy import DEFAULT_ORIGIN, PROJECTIONS
from linksim.mavproto.local_frame import Origin
from linksim.mavproto.limits import MAX_ACCEL, MAX_GPS_NOISE, MAX_SPEEDUP
from linksim.mavproto.urls import url_problem
from foundation.validation import build_settings, require_finite

MODES = ("mission", "offboard")
POSITION_SOURCES = ("GPS_RAW_INT", "GLOBAL_POSITION_INT")
FLAVORS = ("px4", "ardupilot")

#: Bounds of the own mock's air: a mean wind above this (m/s, about a gale) or turbulence above
#: MAX_GUST_MPS (1-σ per axis) is no multicopter flight, more likely a typo.
MAX_WIND_MPS = 30.0
MAX_GUST_MPS = 10.0

#: Settings that must be finite and > 0, and those that must be finite and >= 0.
POSITIVE = ("speedup", "accel_std", "telemetry_hz", "setpoint_hz", "runup_accel",
            "vehicle_accel_mps2", "reference_accel_fraction", "transit_speed",
            "acceptance_radius_m", "connect_timeout_s", "link_timeout_s", "command_timeout_s",
            "mission_timeout_s", "mission_item_timeout_s", "flight_timeout_s")
NON_NEGATIVE = ("gps_noise_h_m", "gps_noise_v_m", "runup_hold_s", "offboard_final_hold_s",
                "offboard_settle_timeout_s")


class FlightTolerances(BaseModel):
    """What the flown path may deviate from the plan before a check fails (units in the name)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    position_m: float = 5.0  # horizontal tracking tolerance of a plan with r_R = 0; else r_R
    altitude_m: float = 2.0
    timing_s: float = 0.5
    speed_rtol: float = 0.05
    endpoint_m: float = 5.0
    energy_rtol: float = 0.05
    energy_model: str = "exact"
    covert_rtol: float = 0.0  # a covert claim holds at ε, not near it
    secrecy_rtol: float = 0.02

    @model_validator(mode="after")
    def _in_range(self) -> "FlightTolerances":
        values = self.model_dump()
        energy_model = values.pop("energy_model")
        if energy_model not in ("paper", "exact"):
            raise ValueError(f"tolerances: energy_model must be 'paper' or 'exact', got {energy_model!r}")
        require_finite(values, 0.0, prefix="tolerances: ")
        return self


class FlightSettingsError(ValueError):
    """A flight setting is invalid; ``str(err)`` is one line naming it."""


class FlightSettings(BaseModel):
    """Everything :func:`linksim.flight.session.fly_plan` needs besides the plan.

    - ``autopilot``: a pymavlink connection string of a running autopilot (e.g.
      ``udpin:127.0.0.1:14540``, the port PX4 SITL sends to); None starts our own mock
      autopilot (:mod:`linksim.mock_autopilot`) as a subprocess, stopped by PID when the flight ends.
    - ``flavor``: the own mock's firmware flavour (ignored with ``autopilot``: the vehicle's
      HEARTBEAT says what it is).
    - ``mode``: ``mission`` (upload a timed mission and let the vehicle fly it) or ``offboard``
      (stream SET_POSITION_TARGET_GLOBAL_INT setpoints on the slot clock).
    - ``speedup``: the own mock's simulated-clock rate (K times real time); with an external
      autopilot it is measured, not set.
    - ``seed``: the own mock's random seed (GPS noise, turbulence).
    - ``signing_key``: a file with the 32-byte MAVLink 2 signing key (32 raw bytes or 64 hex
      digits, :func:`foundation.keys.read_key_file`); the bridge signs everything it sends and the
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
      offboard reference is shaped to ``reference_accel_fraction`` of it, and at most the
      plan's own a_max (:func:`linksim.flight.reference.reference_accel_limit`), leaving the rest
      to the vehicle's feedback.
    - ``runup_accel``, ``runup_margin``, ``transit_speed``, ``acceptance_radius_m``,
      ``runup_hold_s``: see :mod:`linksim.flight.mission_builder`.
    - ``tolerances``: :class:`FlightTolerances`.
    - ``tlog``, ``rrd``: output files (None: not written).
    - ``connect_timeout_s``, ``command_timeout_s``, ``mission_timeout_s``: wall-clock bounds on
      waiting for the vehicle, for one command or transfer step, and for a whole upload or
      download (``mission_item_timeout_s``: re-request a downloaded item after this long);
      ``flight_timeout_s``: a bound on the simulated flight time from arming to landed;
      ``link_timeout_s``: once connected, the link counts as lost (the flight stops, saying so)
      when no HEARTBEAT of the vehicle arrived for this long (wall, PX4's COM_DL_LOSS_T).
    - ``wind_north_mps``, ``wind_east_mps``: the own mock's mean wind (m/s, towards north and
      east, the mock's ``--wind N,E``; the plan frame's x is east, y north), at most
      :data:`MAX_WIND_MPS`; ``gust_mps``: its turbulence, 1-σ per horizontal axis (m/s,
      ``--gust``), 0 to :data:`MAX_GUST_MPS`. An external autopilot's air is its simulator's
      setting: with ``autopilot`` they must stay 0.
    - ``mock_args``: extra command-line arguments for the own mock.
    - ``geofence``: upload the operating area as an inclusion fence with the mission (and
      enable it on ArduPilot); ``fence_margin_m``: the margin of the derived area around the
      plan's convex hull (None: :func:`linksim.flight.operating_area.automatic_margin`, from
      the vehicle's stopping distance); ``fence_polygon``: (lat, lon) vertices of a given area instead
      (:mod:`linksim.flight.operating_area`).

    Build it from a mapping (a TOML table) with :meth:`from_mapping`: ``origin`` may be
    ``[lat, lon, alt]``, ``tolerances`` a table, paths strings.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True,
                              arbitrary_types_allowed=True)

    autopilot: str | None = None
    flavor: str = "px4"
    mode: str = "offboard"  # mission-mode guidance falls behind the slot clock on turning plans
    speedup: float = 1.0
    seed: int = 0
    signing_key: Path | None = None
    origin: Origin = DEFAULT_ORIGIN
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
    tolerances: FlightTolerances = Field(default_factory=FlightTolerances)
    tlog: Path | None = None
    rrd: Path | None = None
    connect_timeout_s: float = 15.0
    link_timeout_s: float = 10.0
    command_timeout_s: float = 5.0
    mission_timeout_s: float = 60.0
    mission_item_timeout_s: float = 0.25
    flight_timeout_s: float = 1200.0
    wind_north_mps: float = 0.0
    wind_east_mps: float = 0.0
    gust_mps: float = 0.0
    mock_args: tuple[str, ...] = ()
    geofence: bool = True
    fence_margin_m: float | None = None
    fence_polygon: tuple[tuple[float, float], ...] | None = None

    @field_validator("fence_polygon", mode="before")
    @classmethod
    def _polygon(cls, value):
        if isinstance(value, (list, tuple)):
            return tuple(tuple(float(c) for c in v) if isinstance(v, (list, tuple)) else v for v in value)
        return value

    @field_validator("signing_key", "tlog", "rrd", mode="before")
    @classmethod
    def _path(cls, value):
        return Path(value) if isinstance(value, str) else value

    @field_validator("mock_args", mode="before")
    @classmethod
    def _arguments(cls, value):
        return tuple(str(a) for a in value) if isinstance(value, (list, tuple)) else value

    @field_validator("origin", mode="before")
    @classmethod
    def _origin(cls, value):
        """``[lat, lon]``, ``[lat, lon, alt]`` or a table of ``lat_deg``, ``lon_deg``, ``alt_m``."""
        try:
            if isinstance(value, (list, tuple)):
                return Origin(*value)
            if isinstance(value, dict):
                return Origin(**value)
        except TypeError as err:
            raise ValueError(f"origin: {err}") from None
        return value

    @model_validator(mode="after")
    def _in_range(self) -> "FlightSettings":
        for name, allowed in (("mode", MODES), ("flavor", FLAVORS), ("projection", PROJECTIONS),
                              ("position_source", POSITION_SOURCES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        if self.autopilot is not None and not str(self.autopilot).strip():
            raise ValueError("autopilot: empty connection string")
        if self.autopilot is not None and url_problem(self.autopilot):
            raise ValueError(f"autopilot: {url_problem(self.autopilot)}")
        if self.speedup > MAX_SPEEDUP:
            raise ValueError(f"speedup: our mock runs at most {MAX_SPEEDUP:g} times real time, got {self.speedup:g}")
        for name, limit in (("gps_noise_h_m", MAX_GPS_NOISE), ("gps_noise_v_m", MAX_GPS_NOISE),
                            ("vehicle_accel_mps2", MAX_ACCEL)):
            if getattr(self, name) > limit:
                raise ValueError(f"{name}: at most {limit:g} (what our mock simulates), got {getattr(self, name):g}")
        if self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        require_finite({name: getattr(self, name) for name in POSITIVE}, 0.0, inclusive=False)
        require_finite({name: getattr(self, name) for name in NON_NEGATIVE}, 0.0)
        if self.fence_margin_m is not None:
            require_finite({"fence_margin_m": self.fence_margin_m}, 0.0, inclusive=False)
        if self.fence_polygon is not None and (len(self.fence_polygon) < 3 or any(
                len(v) != 2 or not all(isinstance(c, float) and abs(c) < 1e300 for c in v)
                for v in self.fence_polygon)):
            raise ValueError("fence_polygon must be at least 3 finite [lat, lon] vertices")
        if not self.runup_margin >= 1:
            raise ValueError(f"runup_margin must be >= 1, got {self.runup_margin!r}")
        self._air_in_range()
        return self

    def _air_in_range(self) -> None:
        """The own mock's wind and gusts: finite, bounded, and only for the own mock."""
        for name in ("wind_north_mps", "wind_east_mps"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be a finite number, got {getattr(self, name)!r}")
        require_finite({"gust_mps": self.gust_mps}, 0.0)
        speed = math.hypot(self.wind_north_mps, self.wind_east_mps)
        if speed > MAX_WIND_MPS:
            raise ValueError(f"wind_north_mps, wind_east_mps: a mean wind of {speed:g} m/s is above "
                             f"{MAX_WIND_MPS:g} m/s")
        if self.gust_mps > MAX_GUST_MPS:
            raise ValueError(f"gust_mps must be at most {MAX_GUST_MPS:g} m/s, got {self.gust_mps!r}")
        if self.autopilot is not None and self.has_air:
            raise ValueError("wind_north_mps, wind_east_mps, gust_mps: the air of an external autopilot "
                             "(autopilot) is its simulator's setting, not the bridge's")

    @property
    def has_air(self) -> bool:
        """Whether the own mock flies in wind or turbulence."""
        return bool(self.wind_north_mps or self.wind_east_mps or self.gust_mps)

    def mock_air_arguments(self) -> list[str]:
        """The own mock's ``--wind N,E --gust S`` arguments (empty in calm air)."""
        if not self.has_air:
            return []
        return ["--wind", f"{self.wind_north_mps!r},{self.wind_east_mps!r}", "--gust", repr(self.gust_mps)]

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "FlightSettings":
        """Validated settings from a mapping; :class:`FlightSettingsError` (one line) if invalid."""
        return build_settings(cls, values, FlightSettingsError)

    def as_dict(self) -> dict:
        """JSON-ready settings for the flight document (the signing key's path, never its bytes)."""
        out = self.model_dump(mode="json")  # paths as strings, tuples as lists
        out["origin"] = self.origin.as_list()
        return out
