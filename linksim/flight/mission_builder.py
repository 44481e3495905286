"""A plan as something a vehicle can fly: a timed MAVLink mission and a setpoint reference.

The plan (docs/model.md §1) says where the relay is at the end of every segment: q[n] at
time t_n = Σ_{k<=n} δk, with δ1 = αT/N1 for n <= N1 and δ2 = (1-α)T/N2 after, at constant
speed v_n = |q[n] - q[n-1]| / δk along segment n. It also says which phase each slot is in and
the powers: slot n (1..N) spans [t_{n-1}, t_n]; in phase 1 (n <= N1) the source sends with
P_S(n) while the relay jams with P_J ~ U[0, P̂]; in phase 2 the relay forwards with P_R(n).

**Run-up.** The plan starts at q[0] = q_I already at speed v_1 (the paper's model has no
acceleration). A real vehicle takes off at q_I and hovers, so the flight first backs off along
the first segment's direction to a run-up point p_r = q_I - L u_1 with
L = margin · v_1² / (2 a) (a = the vehicle's acceleration budget), stops there, and flies back
through q_I at v_1. The schedule clock t = 0 is the passage of q_I; the plan's slots follow.

**Mission layout** (MISSION_ITEM_INT, ``mission_type`` 0; an ArduPilot-flavoured vehicle gets an
extra home item at seq 0, which it overwrites with its home, so every seq below shifts by one):

====  =================================  =====================================================
seq   command (id)                       meaning
====  =================================  =====================================================
0     NAV_TAKEOFF (22)                   climb to H above q_I (x, y = q_I, z = H)
1     DO_CHANGE_SPEED (178)              transit speed to the run-up point
2     NAV_WAYPOINT (16)                  p_r, hold ``runup_hold_s`` so the vehicle comes to rest
3     DO_CHANGE_SPEED (178)              v_1: the run-up accelerates to the first segment's speed
4     NAV_WAYPOINT (16)                  q[0] = q_I; the schedule clock starts as it is passed
then for each slot n = 1..N:
      USER_2 (31011), n = 1 and N1+1     the phase switch (layout below)
      USER_1 (31010)                     slot n's phase and powers (layout below)
      DO_CHANGE_SPEED (178)              v_n, so that segment n takes δ1 or δ2
      NAV_WAYPOINT (16)                  q[n] (pass-through: hold 0, pass radius 0)
last  NAV_LAND (21)                      land at q[N] = q_F
====  =================================  =====================================================

Positional items use frame 3 (GLOBAL_RELATIVE_ALT; x, y in 1e-7 degrees, z in m above home:
the frame MAVSDK 4.x and current MAVLink recommend for MISSION_ITEM_INT). DO_ and USER items use
frame 2 (MISSION). DO_CHANGE_SPEED: param1 = 1 (ground speed), param2 = speed in m/s,
param3 = -1 (throttle unchanged), param4 = 0 (absolute). NAV_WAYPOINT: param1 = hold time s,
param2 = acceptance radius m, param3 = 0 (pass through), param4 = NaN (yaw unchanged).

**MAV_CMD_USER_1 (31010), "relay slot"** — executed when slot n begins (after q[n-1] is reached):

- param1: slot index n (1..N)
- param2: phase, 1 = receive and jam, 2 = decode-and-forward
- param3: P_S(n), the source's transmit power in W (phase 1; 0 in phase 2)
- param4: P_R(n), the relay's forwarding power in W (phase 2; 0 in phase 1)
- x (param5, int): 0, reserved
- y (param6, int): 0, reserved
- z (param7): P̂, the jammer's peak power in W; the relay draws P_J ~ U[0, P̂] (phase 1; 0 in
  phase 2)

**MAV_CMD_USER_2 (31011), "phase switch"** — executed just before the first slot of a phase:

- param1: phase entered (1 or 2)
- param2: first slot of that phase (1 or N1+1)
- param3: slot length of that phase, δ1 or δ2, in s
- param4: number of slots in that phase (N1 or N2)
- x, y: 0, reserved
- z: α, the phase split

MAVLink carries params as float32: powers arrive to 7 significant digits, slot indices exactly.
The same USER_1/USER_2 layouts are sent as COMMAND_LONG in offboard mode, at each slot start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from linksim.flight.geodesy import PlanFrame
from linksim.mavproto.dialect import mavlink
from linksim.mavproto.local_frame import to_degE7
from linksim.mavproto.mission_items import DO_CHANGE_SPEED as MAV_CMD_DO_CHANGE_SPEED
from linksim.mavproto.mission_items import NAV_LAND as MAV_CMD_NAV_LAND
from linksim.mavproto.mission_items import NAV_TAKEOFF as MAV_CMD_NAV_TAKEOFF
from linksim.mavproto.mission_items import NAV_WAYPOINT as MAV_CMD_NAV_WAYPOINT
from linksim.mavproto.mission_items import USER_COMMANDS, MissionItem

# The MAVLink ids used here (common.xml): the commands from the shared command set.
MAV_CMD_USER_1, MAV_CMD_USER_2 = USER_COMMANDS[:2]  # "relay slot", "phase switch"
#: Every command a mission of :func:`build_mission` holds (what
#: :func:`linksim.flight.mission_schedule.schedule_from_mission` decodes).
RELAY_MISSION_COMMANDS = (MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT, MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_USER_1,
                          MAV_CMD_USER_2, MAV_CMD_NAV_LAND)
SPEED_TYPE_GROUND = 1

#: Relay phases as carried in USER_1 param2 and USER_2 param1.
PHASE_RECEIVE_AND_JAM = 1
PHASE_FORWARD = 2


class MissionBuildError(ValueError):
    """A plan cannot be turned into a flyable mission; ``str(err)`` is one line."""


@dataclass(frozen=True)
class FlightProfile:
    """How a plan is flown, in plan coordinates (x east, y north, m; times in s from q[0]).

    ``arrival_times[n]`` is t_n (t_0 = 0, t_N = T); slot n spans
    [arrival_times[n-1], arrival_times[n]]. Phase-1 slots are 1..N1.
    """

    waypoints: np.ndarray  # (N+1, 2) q[0..N], m
    altitude: float  # H, m above ground
    durations: np.ndarray  # (N,) δ of segment n, s
    arrival_times: np.ndarray  # (N+1,) t_n, s
    speeds: np.ndarray  # (N,) v_n, m/s
    N1: int
    N2: int
    alpha: float
    T: float
    P_S: np.ndarray  # (N1,) W
    P_R: np.ndarray  # (N2,) W
    P_J_max: float  # W
    runup_start: np.ndarray  # (2,) p_r, m
    runup_length: float  # L = |q[0] - p_r|, m
    runup_accel: float  # constant acceleration of the reference run-up, m/s²
    relay_error: float = 0.0  # r_R of the plan, m: how far from q[n] its guarantees still hold
    a_max: float | None = None  # the plan's acceleration limit, m/s² (None: unlimited)

    @property
    def N(self) -> int:
        return self.N1 + self.N2

    @property
    def runup_duration(self) -> float:
        """Time of the reference run-up from rest at p_r to q[0] at v_1, s."""
        return 2.0 * self.runup_length / self.speeds[0] if self.speeds[0] > 0 else 0.0

    def segment_directions(self) -> np.ndarray:
        """Unit vector of each segment, shape (N, 2); zero for a zero-length segment."""
        d = np.diff(self.waypoints, axis=0)
        length = np.linalg.norm(d, axis=1, keepdims=True)
        return np.divide(d, length, out=np.zeros_like(d), where=length > 0)


def flight_profile(plan, runup_accel: float = 3.0, runup_margin: float = 1.5) -> FlightProfile:
    """The :class:`FlightProfile` of a :class:`planner.plan.Plan`.

    ``runup_accel`` is the acceleration budget a (m/s²) the run-up length is sized for, and
    ``runup_margin`` (>= 1) the factor on the minimum length v_1²/(2a), so a vehicle that
    accelerates a little slower than a still reaches v_1 by q[0].
    """
    from planner import model

    if not runup_accel > 0:
        raise MissionBuildError(f"runup_accel must be > 0 m/s², got {runup_accel!r}")
    if not runup_margin >= 1:
        raise MissionBuildError(f"runup_margin must be >= 1, got {runup_margin!r}")
    sc, design = plan.scenario, plan.design
    q = np.asarray(design.waypoints, dtype=float)
    durations = model.segment_durations(design.alpha, sc.T, sc.N1, sc.N2)
    speeds = model.segment_speeds(q, design.alpha, sc.T, sc.N1, sc.N2)
    arrival = np.concatenate([[0.0], np.cumsum(durations)])
    first = q[1] - q[0]
    length0 = float(np.linalg.norm(first))
    if length0 == 0:
        raise MissionBuildError("waypoints: the first segment has zero length, the run-up "
                                "direction is undefined")
    runup_length = runup_margin * speeds[0] ** 2 / (2.0 * runup_accel)
    runup_start = q[0] - runup_length * first / length0
    reference_accel = speeds[0] ** 2 / (2.0 * runup_length)
    return FlightProfile(
        waypoints=q, altitude=float(sc.H), durations=durations, arrival_times=arrival,
        speeds=speeds, N1=sc.N1, N2=sc.N2, alpha=float(design.alpha), T=float(sc.T),
        P_S=np.asarray(design.P_S, dtype=float), P_R=np.asarray(design.P_R, dtype=float),
        P_J_max=float(sc.P_J_max), runup_start=runup_start, runup_length=float(runup_length),
        runup_accel=float(reference_accel), relay_error=float(sc.r_R), a_max=sc.a_max)


def reference_state(profile: FlightProfile, t) -> tuple[np.ndarray, np.ndarray]:
    """Planned position (..., 3) and velocity (..., 3) at schedule times ``t`` (s; 0 = q[0]).

    Before the run-up the reference rests at p_r; during it, it accelerates uniformly to v_1 at
    q[0] (t = 0); for 0 <= t <= T it moves at constant speed along each segment, reaching q[n]
    at t_n; after T it rests at q[N]. The third coordinate is the altitude H (velocity 0).
    """
    t = np.asarray(t, dtype=float)
    q, times = profile.waypoints, profile.arrival_times
    u1 = profile.segment_directions()[0]
    pos = np.empty(t.shape + (2,))
    vel = np.zeros(t.shape + (2,))
    # schedule part: piecewise linear through (t_n, q[n])
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, profile.N - 1)
    frac = np.clip((t - times[idx]) / profile.durations[idx], 0.0, 1.0)
    seg = q[idx + 1] - q[idx]
    pos[...] = q[idx] + frac[..., None] * seg
    inside = (t >= 0) & (t <= times[-1])
    vel[inside] = (seg / profile.durations[idx][..., None])[inside]
    # run-up: s(τ) = ½ a τ², τ = t + t_run, ending at q[0] with speed v_1
    t_run = profile.runup_duration
    a = profile.runup_accel
    tau = np.clip(t + t_run, 0.0, t_run)
    before = t < 0
    dist = 0.5 * a * tau**2
    pos[before] = (profile.runup_start + dist[..., None] * u1)[before]
    vel[before] = ((a * tau)[..., None] * u1)[before]
    after = t > times[-1]
    pos[after] = q[-1]
    vel[after] = 0.0
    alt = np.full(t.shape + (1,), profile.altitude)
    return np.concatenate([pos, alt], axis=-1), np.concatenate([vel, np.zeros(t.shape + (1,))], axis=-1)


@dataclass(frozen=True)
class MissionLayout:
    """A built mission and where its parts are, by seq."""

    items: tuple[MissionItem, ...]
    runup_seq: int
    waypoint_seq: tuple[int, ...]  # NAV_WAYPOINT of q[0..N]
    slot_seq: tuple[int, ...]  # USER_1 of slots 1..N
    phase_seq: tuple[int, int]  # USER_2 of phases 1 and 2
    land_seq: int
    home_item: bool  # seq 0 is an ArduPilot-style home placeholder

    def __len__(self) -> int:
        return len(self.items)


def slot_command_params(profile: FlightProfile, n: int) -> tuple[float, float, float, float, int, int, float]:
    """(param1..param4, x, y, z) of MAV_CMD_USER_1 for slot ``n`` (1..N); layout in the module doc."""
    if n <= profile.N1:
        return (float(n), float(PHASE_RECEIVE_AND_JAM), float(profile.P_S[n - 1]), 0.0,
                0, 0, float(profile.P_J_max))
    return (float(n), float(PHASE_FORWARD), 0.0, float(profile.P_R[n - profile.N1 - 1]), 0, 0, 0.0)


def phase_command_params(profile: FlightProfile, phase: int) -> tuple[float, float, float, float, int, int, float]:
    """(param1..param4, x, y, z) of MAV_CMD_USER_2 when ``phase`` (1 or 2) begins."""
    if phase == PHASE_RECEIVE_AND_JAM:
        return (1.0, 1.0, float(profile.durations[0]), float(profile.N1), 0, 0, profile.alpha)
    return (2.0, float(profile.N1 + 1), float(profile.durations[-1]), float(profile.N2), 0, 0,
            profile.alpha)


def build_mission(profile: FlightProfile, frame: PlanFrame, *, home_item: bool = False,
                  transit_speed: float = 5.0, runup_hold_s: float = 2.0,
                  acceptance_radius_m: float = 1.0) -> MissionLayout:
    """The timed mission of ``profile`` (layout in the module docstring).

    ``home_item`` prepends the seq-0 home placeholder an ArduPilot vehicle expects.
    ``transit_speed`` (m/s) is used from take-off to the run-up point, ``runup_hold_s`` is the
    hold there, ``acceptance_radius_m`` the waypoint acceptance radius.
    """
    for name, value in (("transit_speed", transit_speed), ("acceptance_radius_m", acceptance_radius_m)):
        if not (math.isfinite(value) and value > 0):
            raise MissionBuildError(f"{name} must be > 0, got {value!r}")
    if not (math.isfinite(runup_hold_s) and runup_hold_s >= 0):
        raise MissionBuildError(f"runup_hold_s must be >= 0, got {runup_hold_s!r}")
    H = profile.altitude
    nan = float("nan")
    items: list[MissionItem] = []

    def add(command, item_frame, p1=0.0, p2=0.0, p3=0.0, p4=0.0, x=0, y=0, z=0.0) -> int:
        items.append(MissionItem(seq=len(items), command=command, frame=item_frame, param1=float(p1),
                                 param2=float(p2), param3=float(p3), param4=float(p4),
                                 x=int(x), y=int(y), z=float(z)))
        return len(items) - 1

    def latlon(point):
        lat, lon, _ = frame.to_geodetic(np.asarray(point, dtype=float), H)
        return int(to_degE7(lat)), int(to_degE7(lon))

    def speed(v):
        add(MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_FRAME_MISSION, SPEED_TYPE_GROUND, v, -1.0, 0.0)

    q0 = latlon(profile.waypoints[0])
    if home_item:
        add(MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL, 0, 0, 0, 0, *q0, frame.origin.alt_m)
    add(MAV_CMD_NAV_TAKEOFF, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, nan, *q0, H)
    speed(transit_speed)
    runup = add(MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, runup_hold_s,
                acceptance_radius_m, 0, nan, *latlon(profile.runup_start), H)
    speed(profile.speeds[0])
    waypoints = [add(MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, acceptance_radius_m,
                     0, nan, *q0, H)]
    slots, phases = [], []
    for n in range(1, profile.N + 1):
        if n in (1, profile.N1 + 1):
            phases.append(add(MAV_CMD_USER_2, mavlink.MAV_FRAME_MISSION,
                              *phase_command_params(profile, 1 if n == 1 else 2)))
        slots.append(add(MAV_CMD_USER_1, mavlink.MAV_FRAME_MISSION, *slot_command_params(profile, n)))
        speed(profile.speeds[n - 1])
        waypoints.append(add(MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0,
                             acceptance_radius_m, 0, nan, *latlon(profile.waypoints[n]), H))
    land = add(MAV_CMD_NAV_LAND, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, 0, 0, 0, nan,
               *latlon(profile.waypoints[-1]), 0.0)
    return MissionLayout(items=tuple(items), runup_seq=runup,
                         waypoint_seq=tuple(waypoints), slot_seq=tuple(slots),
                         phase_seq=(phases[0], phases[1]), land_seq=land, home_item=home_item)


def flight_mission(profile, frame, settings, *, home_item: bool) -> MissionLayout:
    """The timed mission a flight with ``settings`` uploads (``home_item``: ArduPilot's seq-0
    home); the file exports write the same items."""
    return build_mission(profile, frame, home_item=home_item, transit_speed=settings.transit_speed,
                         runup_hold_s=settings.runup_hold_s, acceptance_radius_m=settings.acceptance_radius_m)


def float32(value: float) -> float:
    """``value`` as MAVLink's float32 fields carry it (NaN stays NaN)."""
    return float(np.float32(value))


def as_transmitted(item: MissionItem) -> MissionItem:
    """``item`` with its float fields rounded to float32, as a vehicle stores and returns it."""
    return replace(item, param1=float32(item.param1), param2=float32(item.param2),
                   param3=float32(item.param3), param4=float32(item.param4), z=float32(item.z))


def item_differences(sent: MissionItem, received: MissionItem) -> list[str]:
    """Fields where a downloaded item differs from the uploaded one (float32-exact comparison)."""
    want = as_transmitted(sent)
    out = []
    for name in ("seq", "command", "frame", "x", "y", "autocontinue", "mission_type"):
        if getattr(want, name) != getattr(received, name):
            out.append(f"{name} {getattr(received, name)!r} != {getattr(want, name)!r}")
    for name in ("param1", "param2", "param3", "param4", "z"):
        a, b = getattr(want, name), float32(getattr(received, name))
        if not (a == b or (math.isnan(a) and math.isnan(b))):
            out.append(f"{name} {b!r} != {a!r}")
    return out


def compare_missions(sent, received, skip_seq: tuple[int, ...] = ()) -> list[str]:
    """Item-by-item differences between an uploaded and a downloaded mission (empty = equal).

    ``skip_seq`` lists items the vehicle owns (an ArduPilot home at seq 0 becomes its home).
    """
    sent, received = list(sent), list(received)
    out = []
    if len(sent) != len(received):
        out.append(f"mission has {len(received)} items on the vehicle, {len(sent)} uploaded")
    for a, b in zip(sent, received):
        if a.seq in skip_seq:
            continue
        diffs = item_differences(a, b)
        if diffs:
            out.append(f"item {a.seq} (command {a.command}): " + "; ".join(diffs))
    return out
