"""Helpers shared by the flight tests (plans come from tests/conftest.py's session fixtures)."""

from __future__ import annotations

import numpy as np

from linksim.flight.geodesy import DEFAULT_ORIGIN, PlanFrame
from linksim.flight.mission_builder import flight_profile, reference_state

#: Both projections are tested; the default one needs linksim.mavproto.local_frame.
WGS84 = PlanFrame(DEFAULT_ORIGIN, "wgs84")


def synthetic_flight(plan, *, noise_h=0.5, noise_v=0.8, rate_hz=20.0, seed=0, t_clock=1000.0,
                     before=20.0, after=10.0, offset=None):
    """A flight that follows the plan's reference exactly, seen through noisy telemetry.

    Returns (profile, times on a vehicle clock, true positions, measured positions). ``offset``
    is an optional function (true positions (M, 3), schedule times (M,) in s from q[0])
    -> displacement (M, 3), m.
    """
    profile = flight_profile(plan)
    t = np.arange(-profile.runup_duration - before, profile.T + after, 1.0 / rate_hz)
    true, _ = reference_state(profile, t)
    if offset is not None:
        true = true + offset(true, t)
    rng = np.random.default_rng(seed)
    measured = true + rng.normal(0.0, [noise_h, noise_h, noise_v], size=true.shape)
    return profile, t + t_clock, true, measured


def battery_counter(plan, profile, times, t_clock=1000.0, scale=1.0):
    """A cumulative energy counter (J) drawn by the exact propulsion power along the reference."""
    from planner.design import propulsion_constants
    from planner.model import propulsion_power

    t = np.asarray(times) - t_clock
    _, vel = reference_state(profile, t)
    power = propulsion_power(np.linalg.norm(vel[:, :2], axis=1), "exact",
                             **propulsion_constants(plan.scenario))
    energy = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(t))])
    return scale * energy


def straight_plan(overrides=("N1=10", "N2=10", "covert_margin=0.02")):
    """A dynamically feasible plan: the straight line q_I -> q_F at α = 1/2 (so δ1 = δ2 and the
    speed is constant), powers by the planner's closed form. Not optimized (the scheme label is
    the nearest one, ben2); it is what a vehicle with any acceleration limit can fly exactly.
    Designed 2 % inside its covert cap: its flights are judged at zero covert tolerance, and
    at the cap itself the decimetres of a GPS-noisy track already cost ~0.2 % of ε."""
    from planner.plan import Plan
    from planner.scenario import build_scenario
    from planner.solvers.schemes import straight_start

    scenario = build_scenario(overrides=overrides)
    design = straight_start(scenario, alpha=scenario.N1 / scenario.N)
    solver = {"name": "none: straight line at alpha = N1/N (test fixture)", "statuses": [],
              "solver_time": 0.0, "wall_time": 0.0, "iterations": 0, "retries": 0,
              "notes": ["fixed straight constant-speed design, powers by the closed form"]}
    return Plan(scheme="ben2", scenario=scenario, design=design, solver=solver)


def drive_vehicle(profile, shaped=None, *, accel=5.0, v_max=50.0, wind_ne=(0.0, 0.0), gust=0.0, seed=0,
                  setpoint_period=0.1):
    """The mock's vehicle model (no MAVLink) following the offboard reference as the bridge
    streams it: position + velocity setpoints half a period ahead, held for ``setpoint_period``
    s, from q[0] at v_1 and altitude H; ``accel``, ``v_max`` (m/s², m/s) are the vehicle's limits,
    ``wind_ne`` (m/s) and ``gust`` (m/s, 1-σ per axis) its air. ``shaped``: a ShapedReference (None: the plan's
    piecewise-linear path). Returns the horizontal error at each slot instant t_n (N,), m."""
    from linksim.mock_autopilot.vehicle import Environment, Setpoint, Vehicle, VehicleLimits

    vehicle = Vehicle(VehicleLimits(v_max=v_max, a_max=accel),
                      Environment(wind_north=wind_ne[0], wind_east=wind_ne[1], gust_std=gust), seed=seed)
    vehicle.armed, vehicle.landed = True, False
    p0, v0 = reference_state(profile, np.array([0.0]))
    vehicle.east, vehicle.north, vehicle.down = p0[0, 0], p0[0, 1], -profile.altitude
    vehicle.ve, vehicle.vn = v0[0, 0], v0[0, 1]

    def reference(tau):
        if shaped is not None and 0.0 <= tau <= profile.T:
            return shaped.state(tau)
        pos, vel = reference_state(profile, np.array([min(tau, profile.T)]))
        return pos[0, :2], vel[0, :2]

    hold = max(int(round(setpoint_period / vehicle.dt)), 1)
    steps = int(round(profile.T / vehicle.dt))
    east_north = np.empty((steps + 1, 2))
    sp = None
    for k in range(steps + 1):
        if k % hold == 0:
            pos, vel = reference(k * vehicle.dt + setpoint_period / 2)
            sp = Setpoint("track", pos[1], pos[0], -profile.altitude, vel[1], vel[0], 0.0)
        east_north[k] = vehicle.east, vehicle.north
        vehicle.step(sp)
    index = np.round(profile.arrival_times[1:] / vehicle.dt).astype(int)
    return np.linalg.norm(east_north[index] - profile.waypoints[1:], axis=1)
