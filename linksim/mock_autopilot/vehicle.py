"""A point-mass multicopter on a simulated clock: speed and acceleration limits, climb, wind,
GPS noise and a battery drawn down by a propulsion power model passed in (:mod:`.power`).

No MAVLink here. :class:`Vehicle` advances in fixed steps ``dt`` of simulated time; each step
follows one :class:`Setpoint` from the navigator:

- horizontal: *goto* flies towards a point at a commanded speed (braking to stop on it when
  ``stop``), *track* follows a streamed position and/or velocity (P on position plus the
  velocity as feed-forward, as PX4's position controller does); the velocity change per step is
  limited by ``a_max`` and the speed by ``v_max`` (the scenario's V_max);
- vertical: a P law on altitude limited by the climb and descent rates, or a commanded rate;
- wind: the controller holds ground velocity against the mean wind, which only changes the air
  speed (and so the power); turbulence is an Ornstein-Uhlenbeck velocity disturbance per axis
  that the controller does not anticipate, so it moves the vehicle off its path;
- GPS: a fix every ``1/gps_rate`` s, truth plus white Gaussian noise;
- battery: energy = ∫ P(|v_air|) dt while in the air, with P the ``propulsion`` power model
  (:mod:`.power`; by default the planner's ``exact`` rotary-wing model at the paper's constants,
  sampled: the paper's own model is infinite at hover, which a real battery is not). Vertical
  and take-off/landing transients are not in the paper's level-flight model and are not added.

Every random draw comes from generators seeded by ``seed``, consumed once per step or fix, so
two vehicles given the same setpoints at the same steps produce identical states.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from foundation.validation import sign_problem
from linksim.mock_autopilot.power import DEFAULT_POWER, PowerModel
from linksim.mavproto.limits import MAX_ACCEL, MAX_GPS_NOISE, MAX_GUST_STD, MAX_SPEED, MAX_WIND

GRAVITY = 9.80665  # m/s²


def _check_sign(name: str, value: float, allow_zero: bool = False) -> None:
    """Raise ValueError unless ``value`` is a finite number > 0 (>= 0 with ``allow_zero``)."""
    problem = sign_problem(value, allow_zero)
    if problem is not None:
        raise ValueError(f"{name} {problem}, got {value!r}")


@dataclass(frozen=True)
class VehicleLimits:
    """Kinematic limits and controller gains (SI units)."""

    v_max: float = 50.0  # m/s, horizontal speed limit (scenario V_max)
    a_max: float = 5.0  # m/s², horizontal acceleration limit
    climb_rate: float = 5.0  # m/s, maximum climb rate
    descent_rate: float = 3.0  # m/s, maximum descent rate
    land_speed: float = 1.0  # m/s, final descent rate below land_slow_alt
    land_slow_alt: float = 5.0  # m above ground where landing slows to land_speed
    a_z_max: float = 4.0  # m/s², vertical acceleration limit
    position_gain: float = 1.0  # 1/s, horizontal P gain on position error (track law)
    altitude_gain: float = 2.0  # 1/s, vertical P gain on altitude error

    def __post_init__(self):
        for name in ("v_max", "a_max", "climb_rate", "descent_rate", "land_speed", "a_z_max",
                     "position_gain", "altitude_gain"):
            _check_sign(name, getattr(self, name))
        for name, limit in (("v_max", MAX_SPEED), ("a_max", MAX_ACCEL)):
            if getattr(self, name) > limit:
                raise ValueError(f"{name} must be at most {limit:g}, got {getattr(self, name):g}")
        _check_sign("land_slow_alt", self.land_slow_alt, allow_zero=True)


@dataclass(frozen=True)
class Environment:
    """Wind and sensor noise. All zero by default: a calm day and a perfect GPS."""

    wind_north: float = 0.0  # m/s, mean wind towards north
    wind_east: float = 0.0  # m/s, mean wind towards east
    gust_std: float = 0.0  # m/s, standard deviation of turbulence per horizontal axis
    gust_tau: float = 3.0  # s, turbulence correlation time
    gps_noise_h: float = 0.0  # m, GPS position noise std per horizontal axis
    gps_noise_v: float = 0.0  # m, GPS altitude noise std
    gps_rate: float = 10.0  # Hz, GPS fix rate

    def __post_init__(self):
        for name in ("wind_north", "wind_east"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if math.hypot(self.wind_north, self.wind_east) > MAX_WIND:
            raise ValueError(f"wind: at most {MAX_WIND:g} m/s, got {math.hypot(self.wind_north, self.wind_east):g}")
        for name in ("gust_std", "gps_noise_h", "gps_noise_v"):
            _check_sign(name, getattr(self, name), allow_zero=True)
        for name, limit in (("gust_std", MAX_GUST_STD), ("gps_noise_h", MAX_GPS_NOISE), ("gps_noise_v", MAX_GPS_NOISE)):
            if getattr(self, name) > limit:
                raise ValueError(f"{name} must be at most {limit:g} m{'/s' if name == 'gust_std' else ''}, "
                                 f"got {getattr(self, name):g}")
        _check_sign("gust_tau", self.gust_tau)
        _check_sign("gps_rate", self.gps_rate)


@dataclass(frozen=True)
class Battery:
    """A Li-ion pack: capacity and cell count give voltage and charge from drawn energy."""

    capacity_wh: float = 100.0  # Wh
    cells: int = 4
    cell_full_v: float = 4.2
    cell_empty_v: float = 3.5

    def __post_init__(self):
        _check_sign("capacity_wh", self.capacity_wh)
        if not (isinstance(self.cells, int) and self.cells >= 1):
            raise ValueError(f"cells must be an integer >= 1, got {self.cells!r}")
        if not self.cell_full_v > self.cell_empty_v > 0:
            raise ValueError("cell_full_v must exceed cell_empty_v > 0")

    def remaining(self, energy_j: float) -> float:
        """Fraction of capacity left, in [0, 1]."""
        return max(0.0, 1.0 - energy_j / (self.capacity_wh * 3600.0))

    def voltage(self, energy_j: float) -> float:
        """Open-circuit pack voltage, V, linear in the remaining fraction."""
        r = self.remaining(energy_j)
        return self.cells * (self.cell_empty_v + r * (self.cell_full_v - self.cell_empty_v))


@dataclass(frozen=True)
class Setpoint:
    """What the navigator asks for during one step (the laws: the module docstring).

    Horizontal ``law``: ``"goto"`` (to ``north, east`` at ``speed``), ``"track"`` (``north, east``
    when given, ``vn, ve`` as feed-forward) or ``"idle"`` (brake to zero velocity). Vertical:
    ``down`` (m, NED: negative is up) with ``vd`` as feed-forward, only ``vd`` (a rate), or
    neither (hold the vertical velocity at zero).
    """

    law: str = "idle"
    north: float | None = None
    east: float | None = None
    down: float | None = None
    vn: float | None = None
    ve: float | None = None
    vd: float | None = None
    speed: float = math.inf
    stop: bool = True
    climb_rate: float | None = None  # overrides the vehicle's climb limit (m/s) if lower
    descent_rate: float | None = None  # overrides the vehicle's descent limit if lower

    @property
    def climbs(self) -> bool:
        """Whether it asks to leave the ground: a target above 5 cm, or an upward rate."""
        if self.down is not None:
            return self.down < -0.05
        return self.vd is not None and self.vd < 0.0


@dataclass(frozen=True, kw_only=True)
class NedState:
    """A NED position (m from home) and velocity (m/s)."""

    north: float
    east: float
    down: float
    vn: float
    ve: float
    vd: float


@dataclass(frozen=True, kw_only=True)
class GpsFix(NedState):
    """One GPS fix: position and velocity as measured, at sim time ``t`` (s)."""

    t: float


class Vehicle:
    """The simulated multicopter. Mutable; owned by one thread (the autopilot loop)."""

    def __init__(self, limits: VehicleLimits = VehicleLimits(), environment: Environment = Environment(),
                 propulsion: PowerModel = DEFAULT_POWER, battery: Battery = Battery(), *,
                 seed: int = 0, dt: float = 0.02):
        _check_sign("dt", dt)
        self.limits, self.env, self.propulsion, self.battery = limits, environment, propulsion, battery
        self.dt = float(dt)
        self.steps = 0
        self.t = 0.0  # s, simulated time since boot
        self.north = self.east = self.down = 0.0  # m, NED from home (down = 0 on the ground)
        self.vn = self.ve = self.vd = 0.0  # m/s, commanded (controller) velocity
        self.gust_n = self.gust_e = 0.0  # m/s, turbulence added to the ground velocity
        self.an = self.ae = 0.0  # m/s², last horizontal acceleration
        self.roll = self.pitch = self.yaw = 0.0  # rad
        self.roll_rate = self.pitch_rate = self.yaw_rate = 0.0  # rad/s
        self.armed = False
        self.landed = True
        self.energy_j = 0.0  # J drawn from the battery
        self.charge_c = 0.0  # C drawn from the battery
        self.power_w = 0.0  # W, propulsion power during the last settled step
        self._airspeeds: list[float] = []
        seeds = np.random.SeedSequence(int(seed)).spawn(2)
        self._gust_rng = np.random.default_rng(seeds[0])
        self._gps_rng = np.random.default_rng(seeds[1])
        self._gust_draws = np.empty((0, 2))
        self._gust_index = 0
        self._gps_period = 1.0 / environment.gps_rate
        self._next_gps = 0.0
        self._sample_gps()  # the first fix, at t = 0

    # ------------------------------------------------------------------ derived state
    @property
    def ground_vn(self) -> float:
        return self.vn + self.gust_n

    @property
    def ground_ve(self) -> float:
        return self.ve + self.gust_e

    @property
    def ground_speed(self) -> float:
        return math.hypot(self.ground_vn, self.ground_ve)

    @property
    def airspeed(self) -> float:
        """Horizontal air speed, m/s: the controller's velocity relative to the mean wind."""
        return math.hypot(self.vn - self.env.wind_north, self.ve - self.env.wind_east)

    # ------------------------------------------------------------------ stepping
    def step(self, sp: Setpoint) -> None:
        """Advance one step of ``dt`` seconds following ``sp``."""
        dt, lim = self.dt, self.limits
        if not self.armed or (self.landed and not sp.climbs):
            self._rest_on_ground(dt)
            return
        self.landed = False

        dn, de = self._desired_ground_velocity(sp)
        ddn, dde = dn - self.vn, de - self.ve
        dv = math.hypot(ddn, dde)
        dv_max = lim.a_max * dt
        if dv > dv_max:
            ddn, dde = ddn / dv * dv_max, dde / dv * dv_max
        self.an, self.ae = ddn / dt, dde / dt
        self.vn += ddn
        self.ve += dde

        # vertical desired velocity (NED: positive vd descends)
        climb = min(lim.climb_rate, sp.climb_rate) if sp.climb_rate else lim.climb_rate
        descent = min(lim.descent_rate, sp.descent_rate) if sp.descent_rate else lim.descent_rate
        if sp.down is not None:
            vz = (sp.vd or 0.0) + lim.altitude_gain * (sp.down - self.down)
        elif sp.vd is not None:
            vz = sp.vd
        else:
            vz = 0.0
        vz = min(max(vz, -climb), descent)
        dvz = min(max(vz - self.vd, -lim.a_z_max * dt), lim.a_z_max * dt)
        self.vd += dvz

        self._advance_turbulence(dt)
        self.north += (self.vn + self.gust_n) * dt
        self.east += (self.ve + self.gust_e) * dt
        self.down += self.vd * dt
        if self.down >= 0.0 and self.vd >= 0.0:
            self._touch_down()
        else:
            self._airspeeds.append(self.airspeed)
        self._update_attitude(dt)
        self._tick(dt)

    def _desired_ground_velocity(self, sp: Setpoint) -> tuple[float, float]:
        """The horizontal velocity (north, east) the controller wants for ``sp``, m/s."""
        lim = self.limits
        if sp.law == "goto" and sp.north is not None:
            en, ee = sp.north - self.north, sp.east - self.east
            dist = math.hypot(en, ee)
            speed = min(sp.speed, lim.v_max)
            if sp.stop:
                # brake at half the acceleration limit so the stop is reached without overshoot
                speed = min(speed, math.sqrt(lim.a_max * dist), 2.0 * dist)
            if dist > 1e-9:
                return en / dist * speed, ee / dist * speed
            return 0.0, 0.0
        if sp.law == "track":
            dn, de = sp.vn or 0.0, sp.ve or 0.0
            if sp.north is not None and sp.east is not None:
                dn += lim.position_gain * (sp.north - self.north)
                de += lim.position_gain * (sp.east - self.east)
            norm = math.hypot(dn, de)
            if norm > lim.v_max:
                dn, de = dn / norm * lim.v_max, de / norm * lim.v_max
            return dn, de
        return 0.0, 0.0

    def _rest_on_ground(self, dt: float) -> None:
        if not self.landed:  # disarmed in the air: the mock drops it to the ground
            self._touch_down()
        self.vn = self.ve = self.vd = 0.0
        self.an = self.ae = 0.0
        self.roll = self.pitch = 0.0
        self.roll_rate = self.pitch_rate = self.yaw_rate = 0.0
        self._tick(dt)

    def _touch_down(self) -> None:
        self.down = 0.0
        self.vn = self.ve = self.vd = 0.0
        self.gust_n = self.gust_e = 0.0
        self.landed = True

    def _advance_turbulence(self, dt: float) -> None:
        std = self.env.gust_std
        if std <= 0.0:
            return
        if self._gust_index >= len(self._gust_draws):
            self._gust_draws = self._gust_rng.standard_normal((1024, 2))
            self._gust_index = 0
        zn, ze = self._gust_draws[self._gust_index]
        self._gust_index += 1
        a = dt / self.env.gust_tau
        scale = std * math.sqrt(2.0 * a)
        self.gust_n += -a * self.gust_n + scale * zn
        self.gust_e += -a * self.gust_e + scale * ze

    def _update_attitude(self, dt: float) -> None:
        roll0, pitch0, yaw0 = self.roll, self.pitch, self.yaw
        if math.hypot(self.vn, self.ve) > 0.5:
            self.yaw = math.atan2(self.ve, self.vn)
        cy, sy = math.cos(self.yaw), math.sin(self.yaw)
        a_fwd = self.an * cy + self.ae * sy
        a_right = -self.an * sy + self.ae * cy
        self.pitch = -math.atan2(a_fwd, GRAVITY)
        self.roll = math.atan2(a_right, GRAVITY)
        self.roll_rate = (self.roll - roll0) / dt
        self.pitch_rate = (self.pitch - pitch0) / dt
        self.yaw_rate = math.remainder(self.yaw - yaw0, 2.0 * math.pi) / dt

    def _tick(self, dt: float) -> None:
        self.steps += 1
        self.t = self.steps * dt
        if self.t + 1e-12 >= self._next_gps:
            self._sample_gps()

    def _sample_gps(self) -> None:
        env = self.env
        zn, ze, zd = self._gps_rng.standard_normal(3)
        self.gps = GpsFix(t=self.t, north=self.north + env.gps_noise_h * zn,
                          east=self.east + env.gps_noise_h * ze, down=self.down + env.gps_noise_v * zd,
                          vn=self.ground_vn, ve=self.ground_ve, vd=self.vd)
        self._next_gps += self._gps_period

    # ------------------------------------------------------------------ battery
    def settle_energy(self) -> None:
        """Add the energy of the steps since the last call (one vectorized power evaluation)."""
        if not self._airspeeds:
            self.power_w = 0.0
            return
        power = np.asarray(self.propulsion.power(np.asarray(self._airspeeds)), dtype=float)
        energy = float(np.sum(power)) * self.dt
        self.charge_c += energy / self.battery.voltage(self.energy_j)
        self.energy_j += energy
        self.power_w = float(power[-1])
        self._airspeeds.clear()

    @property
    def battery_voltage(self) -> float:
        return self.battery.voltage(self.energy_j)

    @property
    def battery_current(self) -> float:
        """Current, A, of the last settled power draw."""
        return self.power_w / self.battery_voltage
