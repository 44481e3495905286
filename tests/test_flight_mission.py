"""A plan as a timed MAVLink mission: segment timing, USER item layout, decode, comparison."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flight_fixtures import WGS84

from linksim.mavproto.local_frame import from_degE7
from linksim.flight.mission_builder import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_CMD_USER_1,
    MAV_CMD_USER_2,
    MissionBuildError,
    as_transmitted,
    build_mission,
    compare_missions,
    float32,
    flight_profile,
    reference_state,
)
from linksim.flight.mission_schedule import schedule_from_mission
from linksim.mavproto.dialect import mavlink


@pytest.fixture(scope="module")
def profile(small_prop_plan):
    return flight_profile(small_prop_plan)


@pytest.fixture(scope="module")
def layout(profile):
    return build_mission(profile, WGS84)


def _local(item):
    return WGS84.to_plan(from_degE7(item.x), from_degE7(item.y), item.z)


def test_each_segment_takes_delta1_or_delta2(small_prop_plan, profile, layout):
    sc, design = small_prop_plan.scenario, small_prop_plan.design
    delta1, delta2 = design.alpha * sc.T / sc.N1, (1 - design.alpha) * sc.T / sc.N2
    items = layout.items
    durations = []
    for n in range(1, sc.N + 1):
        seq = layout.waypoint_seq[n]
        speed_item = items[seq - 1]
        assert speed_item.command == MAV_CMD_DO_CHANGE_SPEED and speed_item.param1 == 1
        a, b = _local(items[layout.waypoint_seq[n - 1]]), _local(items[seq])
        durations.append(np.linalg.norm(b[:2] - a[:2]) / float32(speed_item.param2))
    durations = np.array(durations)
    expected = np.where(np.arange(1, sc.N + 1) <= sc.N1, delta1, delta2)
    # 1e-7 degree positions (~1 cm) on 9-16 m segments and float32 speeds
    np.testing.assert_allclose(durations, expected, rtol=2e-3)
    assert abs(durations.sum() - sc.T) < 5e-3  # the errors do not accumulate


def test_layout_order_and_frames(small_prop_plan, profile, layout):
    sc = small_prop_plan.scenario
    items = layout.items
    assert [it.seq for it in items] == list(range(len(items)))
    assert items[0].command == MAV_CMD_NAV_TAKEOFF and items[0].z == sc.H
    assert items[-1].command == MAV_CMD_NAV_LAND and layout.land_seq == len(items) - 1
    assert len(items) == 5 + 3 * sc.N + 2 + 1
    for seq in layout.waypoint_seq:
        it = items[seq]
        assert it.command == MAV_CMD_NAV_WAYPOINT and it.frame == mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT
        assert it.param1 == 0 and math.isnan(it.param4) and it.z == sc.H
    runup = items[layout.runup_seq]
    assert runup.param1 > 0  # the vehicle stops at the run-up point
    np.testing.assert_allclose(_local(runup)[:2], profile.runup_start, atol=0.02)
    np.testing.assert_allclose(_local(items[layout.waypoint_seq[0]])[:2], sc.q_I, atol=0.02)
    np.testing.assert_allclose(_local(items[layout.waypoint_seq[-1]])[:2], sc.q_F, atol=0.02)


def test_user_items_carry_phase_and_powers(small_prop_plan, profile, layout):
    sc, design = small_prop_plan.scenario, small_prop_plan.design
    items = layout.items
    for n, seq in enumerate(layout.slot_seq, start=1):
        it = items[seq]
        assert it.command == MAV_CMD_USER_1 and it.frame == mavlink.MAV_FRAME_MISSION
        assert it.param1 == n and (it.x, it.y) == (0, 0)
        assert items[seq + 2].seq == layout.waypoint_seq[n]  # USER_1, speed, waypoint q[n]
        if n <= sc.N1:
            assert it.param2 == 1 and it.param3 == design.P_S[n - 1] and it.param4 == 0
            assert it.z == sc.P_J_max
        else:
            assert it.param2 == 2 and it.param3 == 0 and it.param4 == design.P_R[n - sc.N1 - 1]
            assert it.z == 0
    p1, p2 = (items[s] for s in layout.phase_seq)
    assert p1.command == p2.command == MAV_CMD_USER_2
    assert p1.seq == layout.slot_seq[0] - 1 and p2.seq == layout.slot_seq[sc.N1] - 1
    assert (p1.param1, p1.param2, p1.param4) == (1, 1, sc.N1)
    assert (p2.param1, p2.param2, p2.param4) == (2, sc.N1 + 1, sc.N2)
    assert p1.param3 == pytest.approx(design.alpha * sc.T / sc.N1, rel=1e-12)
    assert p2.param3 == pytest.approx((1 - design.alpha) * sc.T / sc.N2, rel=1e-12)
    assert p1.z == p2.z == design.alpha


def test_decoded_schedule_matches_the_plan(small_prop_plan, layout):
    sc, design = small_prop_plan.scenario, small_prop_plan.design
    sent = [as_transmitted(it) for it in layout.items]  # what a vehicle stores (float32)
    sched = schedule_from_mission(sent, WGS84)
    assert (sched.N1, sched.N2) == (sc.N1, sc.N2)
    np.testing.assert_allclose(sched.waypoints, design.waypoints, atol=0.012)
    np.testing.assert_allclose(sched.P_S, design.P_S, rtol=1e-7)
    np.testing.assert_allclose(sched.P_R, design.P_R, rtol=1e-7)
    assert sched.alpha == pytest.approx(design.alpha, rel=1e-7)
    assert list(sched.phases) == [1] * sc.N1 + [2] * sc.N2
    delta = np.where(np.arange(1, sc.N + 1) <= sc.N1, *sched.slot_lengths)
    np.testing.assert_allclose(sched.segment_durations(), delta, rtol=2e-3)


def test_decoder_rejects_foreign_and_broken_missions(layout):
    items = list(layout.items)
    with pytest.raises(MissionBuildError, match="USER_2"):
        schedule_from_mission([it for it in items if it.command != MAV_CMD_USER_2], WGS84)
    broken = [it for it in items if it.seq != layout.slot_seq[3]]
    with pytest.raises(MissionBuildError, match="waypoint without"):
        schedule_from_mission(broken, WGS84)


def test_ardupilot_home_item_shifts_every_seq(profile, layout):
    ardu = build_mission(profile, WGS84, home_item=True)
    assert len(ardu) == len(layout) + 1 and ardu.home_item
    assert ardu.items[0].command == MAV_CMD_NAV_WAYPOINT and ardu.items[0].frame == 0
    assert ardu.waypoint_seq == tuple(s + 1 for s in layout.waypoint_seq)
    assert [it.command for it in ardu.items[1:]] == [it.command for it in layout.items]


def test_compare_missions_finds_every_difference(layout):
    items = list(layout.items)
    received = [as_transmitted(it) for it in items]
    assert compare_missions(items, received) == []  # float32 rounding is not a difference
    tampered = list(received)
    k = layout.slot_seq[2]
    tampered[k] = type(tampered[k])(**{**tampered[k].__dict__, "param3": tampered[k].param3 * 2})
    diffs = compare_missions(items, tampered)
    assert len(diffs) == 1 and f"item {k}" in diffs[0] and "param3" in diffs[0]
    assert "items on the vehicle" in compare_missions(items, received[:-1])[0]
    moved = list(received)
    moved[0] = type(moved[0])(**{**moved[0].__dict__, "x": moved[0].x + 1})
    assert compare_missions(items, moved) and compare_missions(items, moved, skip_seq=(0,)) == []


def test_reference_passes_each_waypoint_on_time(small_prop_plan, profile):
    pos, vel = reference_state(profile, profile.arrival_times)
    np.testing.assert_allclose(pos[:, :2], small_prop_plan.design.waypoints, atol=1e-9)
    assert np.all(pos[:, 2] == small_prop_plan.scenario.H)
    u1 = profile.segment_directions()[0]
    p, v = reference_state(profile, np.array([-profile.runup_duration - 1.0, -profile.runup_duration,
                                              0.0, profile.T + 1.0]))
    np.testing.assert_allclose(p[0, :2], profile.runup_start)
    np.testing.assert_allclose(v[0], 0.0)
    np.testing.assert_allclose(p[1, :2], profile.runup_start)
    np.testing.assert_allclose(v[2, :2], profile.speeds[0] * u1)
    np.testing.assert_allclose(p[3, :2], small_prop_plan.scenario.q_F)
    np.testing.assert_allclose(v[3], 0.0)
    # the run-up is long enough for the budgeted acceleration, with the margin
    assert profile.runup_accel <= 3.0 / 1.5 + 1e-12


def test_bad_mission_settings_are_rejected(small_prop_plan, profile):
    with pytest.raises(MissionBuildError, match="runup_accel"):
        flight_profile(small_prop_plan, runup_accel=0.0)
    with pytest.raises(MissionBuildError, match="acceptance_radius_m"):
        build_mission(profile, WGS84, acceptance_radius_m=-1.0)
    design = small_prop_plan.design
    q = np.array(design.waypoints)
    q[1] = q[0]
    stuck = type(small_prop_plan)(scheme="prop", scenario=small_prop_plan.scenario,
                                  design=design.with_(waypoints=q))
    with pytest.raises(MissionBuildError, match="first segment"):
        flight_profile(stuck)
