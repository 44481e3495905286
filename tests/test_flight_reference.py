"""What a plan asks of the vehicle's acceleration, and the closest reference a vehicle can fly."""

from __future__ import annotations

import numpy as np
import pytest
from flight_fixtures import drive_vehicle, straight_plan

from linksim.flight.mission_builder import flight_profile
from linksim.flight.reference import shape_reference
from planner.model import waypoint_accelerations


def test_straight_constant_speed_plan_needs_no_acceleration_and_is_kept():
    profile = flight_profile(straight_plan())
    assert np.max(waypoint_accelerations(profile.waypoints, profile.durations)) < 1e-9
    ref = shape_reference(profile, accel_limit=1.0, speed_limit=50.0)
    assert ref.status == "feasible as planned" and ref.max_deviation_m == 0.0
    pos, vel = ref.state(profile.arrival_times[5])
    np.testing.assert_allclose(pos, profile.waypoints[5], atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(vel), profile.speeds[5], rtol=1e-9)


def test_turning_plan_is_shaped_within_the_limits(sharp_turn_plan):
    small_prop_plan = sharp_turn_plan  # optimized without an acceleration limit: sharp turns
    profile = flight_profile(small_prop_plan)
    need = waypoint_accelerations(profile.waypoints, profile.durations)
    # a velocity jump at a waypoint: |v_{n+1} - v_n| over the mean of the two slot lengths
    v = np.diff(profile.waypoints, axis=0) / profile.durations[:, None]
    k = int(np.argmax(need))
    assert need[k] == pytest.approx(np.linalg.norm(v[k + 1] - v[k]) /
                                    (0.5 * (profile.durations[k] + profile.durations[k + 1])))
    limit = 1.5
    assert need.max() > limit
    ref = shape_reference(profile, accel_limit=limit, speed_limit=small_prop_plan.scenario.V_max)
    assert ref.status == "optimal"
    h = ref.t[1] - ref.t[0]
    acc = np.linalg.norm(np.diff(ref.position, 2, axis=0), axis=1) / h**2
    assert acc.max() <= limit * (1 + 1e-5)
    np.testing.assert_allclose(ref.position[0], profile.waypoints[0], atol=1e-6)
    # a tighter limit can only move the reference further from the plan's points
    looser = shape_reference(profile, accel_limit=2 * limit, speed_limit=small_prop_plan.scenario.V_max)
    assert 0 < looser.max_deviation_m <= ref.max_deviation_m + 1e-6


def test_a_plan_within_the_limit_is_still_shaped_and_then_tracked(small_prop_plan):
    """Waypoint accelerations within the limit average each velocity jump over two slots; the
    piecewise-linear path still jumps at one instant, so it is shaped (to a smooth path through
    the same points) and the mock's vehicle follows that within a metre; streamed unshaped, the
    vehicle starts every turn late and loses the path (negative control)."""
    profile = flight_profile(small_prop_plan)
    need = waypoint_accelerations(profile.waypoints, profile.durations)
    limit = 4.0  # the bridge's default: 0.8 of a 5 m/s² vehicle
    assert 1.0 < need.max() < limit
    ref = shape_reference(profile, accel_limit=limit, speed_limit=small_prop_plan.scenario.V_max)
    assert ref.status == "optimal" and ref.max_deviation_m < 0.05
    h = ref.t[1] - ref.t[0]
    assert np.max(np.linalg.norm(np.diff(ref.position, 2, axis=0), axis=1)) / h**2 <= limit * (1 + 1e-5)
    assert drive_vehicle(profile, ref).max() < 1.0
    assert drive_vehicle(profile, None).max() > 20.0


def test_every_shaped_reference_keeps_its_limits(small_prop_plan):
    """Whatever the solver reports (Clarabel calls some of these solutions inaccurate), the
    reference streamed either meets the limits or is the plan's path with the status saying
    why; the plan's path itself breaks them (negative control of the check)."""
    from linksim.flight.mission_builder import reference_state
    from linksim.flight.reference import within_limits

    profile = flight_profile(small_prop_plan)
    V_max = small_prop_plan.scenario.V_max
    for limit in (2.5, 3.0, 3.5):
        ref = shape_reference(profile, accel_limit=limit, speed_limit=V_max)
        assert ref.status == "optimal", (limit, ref.status)
        assert within_limits(ref.position, ref.t[1] - ref.t[0], limit, V_max)
        assert drive_vehicle(profile, ref, accel=limit / 0.8).max() <= ref.max_deviation_m + 1.0
    base, _ = reference_state(profile, ref.t)
    assert not within_limits(base[:, :2], ref.t[1] - ref.t[0], 3.5, V_max)


def test_the_reference_keeps_within_the_plans_own_acceleration_budget(small_prop_plan):
    """The reference may use 0.8 of the vehicle's acceleration but never more than the plan's
    a_max: what the plan leaves of the vehicle's acceleration is the authority for gusts."""
    from dataclasses import replace

    from linksim.flight.reference import reference_accel_limit
    from linksim.flight.session import _feasibility
    from linksim.flight.flight_settings import FlightSettings

    assert reference_accel_limit(5.0, 0.8, None) == 4.0 and reference_accel_limit(5.0, 0.8, 5.0) == 4.0
    assert reference_accel_limit(5.0, 0.8, 3.0) == 3.0
    settings = FlightSettings()
    for a_max, limit in ((None, 4.0), (5.0, 4.0), (3.0, 3.0)):
        plan = replace(small_prop_plan, scenario=small_prop_plan.scenario.replace(a_max=a_max))
        shaped, feasibility = _feasibility(plan, flight_profile(plan), settings)
        assert shaped.accel_limit == limit and feasibility["reference"]["accel_limit_mps2"] == limit
        assert shaped.peak_accel <= limit * (1 + 1e-5)
        assert feasibility["reference"]["reserve_mps2"] == pytest.approx(5.0 - shaped.peak_accel)


def test_gusts_need_an_acceleration_reserve(small_prop_plan):
    """The mock's vehicle (5 m/s²) in gusts of 3 m/s (τ = 3 s), 8 seeds: following a reference
    that peaks at 3 m/s² (2 m/s² left) it stays within metres of the plan in every seed; at
    4 m/s² (1 m/s² left) it falls behind on the turns and some seeds lose the path for good
    (the README's trackability numbers; a mean wind alone changes nothing)."""
    profile = flight_profile(small_prop_plan)
    V_max = small_prop_plan.scenario.V_max
    reserve2 = shape_reference(profile, accel_limit=3.0, speed_limit=V_max)
    reserve1 = shape_reference(profile, accel_limit=4.0, speed_limit=V_max)
    wide = [drive_vehicle(profile, reserve2, gust=3.0, seed=s).max() for s in range(8)]
    tight = [drive_vehicle(profile, reserve1, gust=3.0, seed=s).max() for s in range(8)]
    assert max(wide) < reserve2.max_deviation_m + 8.0
    assert sum(e > 50.0 for e in tight) >= 2
    calm = drive_vehicle(profile, reserve1)
    np.testing.assert_array_equal(drive_vehicle(profile, reserve1, wind_ne=(6.0, 2.0)), calm)
