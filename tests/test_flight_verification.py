"""Flight verification on synthetic flights: a faithful flight passes every check; each kind of
deviation fails the check it concerns (negative controls)."""

from __future__ import annotations

import numpy as np
import pytest
from flight_fixtures import battery_counter, synthetic_flight

from linksim.flight.estimation import estimate_track
from linksim.flight.flight_settings import FlightTolerances
from linksim.flight.flown_path import along_track_lag, energy_between
from linksim.flight.verification import overall_verdict, verify_flight
from foundation.verdicts import FAIL, INCONCLUSIVE, PASS

T0 = 1000.0


def _fly(plan, offset=None, battery_scale=1.0, battery=True, landing=None, seed=0, accel_std=3.0,
         command_delay=None, **tol):
    profile, t, _, measured = synthetic_flight(plan, offset=offset, seed=seed, t_clock=T0)
    track = estimate_track(t, measured, 0.5, 0.8, accel_std=accel_std)
    # slot items take effect at each slot start, 20 ms late (a waypoint's acceptance radius)
    delay = np.full(profile.N, 0.02) if command_delay is None else command_delay
    kwargs = {"slot_command_times": T0 + profile.arrival_times[:-1] + delay}
    if battery:
        kwargs.update({"battery_times": t,
                       "battery_energy_J": battery_counter(plan, profile, t, T0, battery_scale)})
    if landing is None:
        landing = np.array([*plan.scenario.q_F, 0.0])
    return verify_flight(plan, profile, track, T0, landing_position=landing,
                         tolerances=FlightTolerances(**tol), **kwargs)


def _by_id(result):
    return {c["id"]: c for c in result["checks"]}


def test_faithful_flight_passes_everything_but_zero_tolerance_covertness(small_prop_plan):
    """A flight along the plan's path, seen through GPS noise, passes every check with a covert
    tolerance of 5 %; at the default zero tolerance the r_R = 0 plan, at its covert cap, FAILs
    covertness by what the estimate's decimetres cost (its claim has no slack)."""
    assert FlightTolerances().covert_rtol == 0.0
    result = _fly(small_prop_plan, covert_rtol=0.05)
    checks = _by_id(result)
    assert set(checks) == {"tracking", "timing", "schedule", "speed", "endpoint", "energy",
                           "covertness", "secrecy", "rate_avg"}
    assert checks["schedule"]["requirement"] == "timing"
    for c in result["checks"]:
        assert c["verdict"] == PASS, c
        assert c["margin"] > 0
    assert result["overall"] == PASS
    assert len(result["slots"]) == small_prop_plan.scenario.N
    assert abs(checks["energy"]["value"] / checks["energy"]["reference"] - 1) < 0.01
    strict = _by_id(_fly(small_prop_plan))
    assert strict["covertness"]["verdict"] == FAIL and 1.0 < strict["covertness"]["value"] < 1.05
    assert "worst slot" in strict["covertness"]["message"]
    assert 1 <= strict["covertness"]["worst_slot"] <= small_prop_plan.scenario.N1
    assert all(strict[cid]["verdict"] == PASS for cid in strict if cid != "covertness")


def _with_relay_error(plan, r_R):
    """The same design, its scenario declaring a relay error radius ``r_R`` (m)."""
    from dataclasses import replace

    return replace(plan, scenario=plan.scenario.replace(r_R=r_R))


def test_tracking_is_judged_against_the_plans_relay_error_radius(small_prop_plan):
    """A plan with r_R > 0 is tracked against r_R, whatever position_m says; per-slot rows carry
    the flown error against it; an 8 m offset is outside r_R = 5 in every slot and FAILs with the
    slots named, inside r_R = 10 it PASSes (negative control)."""
    def offset(pos, t):
        return np.tile([0.0, 8.0, 0.0], (len(t), 1))  # 8 m north everywhere
    N = small_prop_plan.scenario.N
    tight = _with_relay_error(small_prop_plan, 5.0)
    result = _fly(tight, offset, position_m=50.0)
    tracking = _by_id(result)["tracking"]
    assert tracking["verdict"] == FAIL and tracking["tolerance"] == 5.0
    assert tracking["tolerance_source"] == "r_R" and tracking["slots_outside"] == list(range(1, N + 1))
    assert "r_R = 5 m" in tracking["message"] and f"slot(s) outside r_R: 1, 2, 3" in tracking["message"]
    assert 1 <= tracking["worst_slot"] <= N
    rows = result["slots"]
    assert all(r["position_tolerance_m"] == 5.0 and r["position_margin_m"] < 0 for r in rows)
    assert rows[0]["position_margin_m"] == pytest.approx(5.0 - rows[0]["position_error_m"])
    assert result["flown"]["r_R_m"] == 5.0 and result["flown"]["position_tolerance_source"] == "r_R"
    assert result["flown"]["slots_outside_position_tolerance"] == list(range(1, N + 1))
    wide = _by_id(_fly(_with_relay_error(small_prop_plan, 10.0), offset, position_m=1.0))["tracking"]
    assert wide["verdict"] == PASS and wide["tolerance"] == 10.0 and wide["slots_outside"] == []
    # r_R = 0: position_m is the tolerance
    plain = _by_id(_fly(small_prop_plan, offset, position_m=9.0))["tracking"]
    assert plain["verdict"] == PASS and plain["tolerance_source"] == "position_m"


def test_a_single_slot_outside_r_R_is_named(small_prop_plan):
    profile, _, _, _ = synthetic_flight(small_prop_plan, t_clock=T0)
    k = 7  # slot 7's instant: a 6 m excursion there only
    t_k = profile.arrival_times[k]

    def bump(pos, t):
        return np.column_stack([np.zeros(len(t)), 6.0 * np.exp(-0.5 * ((t - t_k) / 0.4) ** 2), np.zeros(len(t))])
    tracking = _by_id(_fly(_with_relay_error(small_prop_plan, 3.0), bump, accel_std=50.0))["tracking"]
    assert tracking["verdict"] == FAIL and tracking["worst_slot"] == k and tracking["slots_outside"] == [k]
    assert f"1 slot(s) outside r_R: {k};" in tracking["message"]


def _phase1_mask(plan, t):
    """1 during phase 1 of the schedule (t in s from q[0]; a little margin on both ends)."""
    alpha_T = plan.design.alpha * plan.scenario.T
    return ((t > -1.0) & (t < alpha_T + 1.0)).astype(float)[:, None]


def _largest_horizontal_error(message: str) -> float:
    import re
    return float(re.search(r"largest horizontal error ([0-9.]+) m", message).group(1))


def test_cross_track_offset_fails_tracking(small_prop_plan):
    def offset(pos, t):
        return np.tile([0.0, 8.0, 0.0], (len(t), 1))  # 8 m north everywhere
    checks = _by_id(_fly(small_prop_plan, offset))
    assert checks["tracking"]["verdict"] == FAIL and checks["tracking"]["margin"] < 0
    # the reported error is the offset, give or take the flight's own tracking error
    own = _largest_horizontal_error(_by_id(_fly(small_prop_plan))["tracking"]["message"])
    assert own < 5.0
    assert abs(_largest_horizontal_error(checks["tracking"]["message"]) - 8.0) <= own + 0.01
    assert checks["energy"]["verdict"] == PASS  # an offset does not change the power drawn


def test_path_pushed_away_from_the_warden_fails_covertness(small_prop_plan):
    sc = small_prop_plan.scenario

    def away(pos, t):
        d = pos[:, :2] - np.asarray(sc.q_W)
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        return np.column_stack([15.0 * u, np.zeros(len(t))]) * _phase1_mask(small_prop_plan, t)

    def toward(pos, t):  # by up to 6 m, never past the warden
        d = np.asarray(sc.q_W) - pos[:, :2]
        dist = np.linalg.norm(d, axis=1, keepdims=True)
        step = np.minimum(6.0, 0.8 * dist) * d / dist
        return np.column_stack([step, np.zeros(len(t))]) * _phase1_mask(small_prop_plan, t)

    # the tracking tolerance is widened so that covertness alone judges the path
    bad = _by_id(_fly(small_prop_plan, away, position_m=20.0))
    assert bad["tracking"]["verdict"] == PASS
    assert bad["covertness"]["verdict"] == FAIL and bad["covertness"]["value"] > 1.05
    assert 1 <= bad["covertness"]["worst_slot"] <= sc.N1
    # closer to the warden the relay's jamming is stronger: the constraint gains slack
    good = _by_id(_fly(small_prop_plan, toward, position_m=20.0))
    assert good["covertness"]["verdict"] == PASS and good["covertness"]["value"] < 1.0


def test_higher_altitude_also_breaks_covertness(small_prop_plan):
    # phase 1 at its covert cap 180-330 m from q̂_W: 20 m higher weakens the jamming at W by ~8 %
    def climb(pos, t):
        return np.column_stack([np.zeros((len(t), 2)), np.full(len(t), 20.0)]) * _phase1_mask(small_prop_plan, t)
    checks = _by_id(_fly(small_prop_plan, climb, altitude_m=25.0))
    assert checks["tracking"]["verdict"] == PASS and checks["covertness"]["verdict"] == FAIL


def test_energy_mismatch_fails_energy(small_prop_plan):
    for scale in (1.2, 0.8):
        checks = _by_id(_fly(small_prop_plan, battery_scale=scale))
        assert checks["energy"]["verdict"] == FAIL, scale
        assert checks["tracking"]["verdict"] == PASS
    assert _by_id(_fly(small_prop_plan, battery=False))["energy"]["verdict"] == INCONCLUSIVE


def test_late_vehicle_fails_timing(small_prop_plan):
    profile, t, _, _ = synthetic_flight(small_prop_plan, t_clock=T0)
    from linksim.flight.mission_builder import reference_state

    def late(pos, tt):
        lagged, _ = reference_state(profile, tt - 0.8)  # 0.8 s behind the schedule
        return lagged - pos
    checks = _by_id(_fly(small_prop_plan, late, position_m=50.0, endpoint_m=50.0))
    assert checks["timing"]["verdict"] == FAIL
    assert checks["timing"]["value"] == pytest.approx(0.8, abs=0.1)  # positive = late


def test_late_or_missing_slot_commands_fail_schedule(small_prop_plan):
    N, N1 = small_prop_plan.scenario.N, small_prop_plan.scenario.N1
    late = np.zeros(N)
    late[N1] = 0.9  # the phase switch 0.9 s late
    checks = _by_id(_fly(small_prop_plan, command_delay=late))
    assert checks["schedule"]["verdict"] == FAIL and checks["schedule"]["worst_slot"] == N1 + 1
    missing = np.zeros(N)
    missing[3] = np.nan
    checks = _by_id(_fly(small_prop_plan, command_delay=missing))
    assert checks["schedule"]["verdict"] == INCONCLUSIVE and "never reported" in checks["schedule"]["message"]
    missing[N1] = 0.9
    assert _by_id(_fly(small_prop_plan, command_delay=missing))["schedule"]["verdict"] == FAIL
    checks = _by_id(_fly(small_prop_plan, command_delay=np.full(N, np.nan)))
    assert checks["schedule"]["verdict"] == INCONCLUSIVE


def test_eavesdropper_side_path_fails_secrecy(small_prop_plan):
    sc = small_prop_plan.scenario

    def toward_e(pos, t):
        phase2 = (t > small_prop_plan.design.alpha * sc.T + 0.5).astype(float)[:, None]
        target = np.array([*sc.q_E, pos[0, 2]])
        return (target - pos) * phase2 * np.array([1.0, 1.0, 0.0])
    checks = _by_id(_fly(small_prop_plan, toward_e, position_m=1e4, endpoint_m=1e4, speed_rtol=100.0))
    assert checks["secrecy"]["verdict"] == FAIL and checks["rate_avg"]["verdict"] == FAIL
    assert checks["secrecy"]["worst_slot"] > sc.N1


def test_zigzag_fails_speed_and_landing_elsewhere_fails_endpoint(small_prop_plan):
    sc = small_prop_plan.scenario

    def zigzag(pos, t):
        s = np.sign(np.sin(2 * np.pi * t / (2 * small_prop_plan.design.alpha * sc.T / sc.N1) + 0.5))
        return np.column_stack([np.zeros(len(t)), 60.0 * s, np.zeros(len(t))]) * _phase1_mask(small_prop_plan, t)
    # a wide-open motion model, so that the estimate follows the zig-zag
    checks = _by_id(_fly(small_prop_plan, zigzag, position_m=1e3, accel_std=1e4))
    assert checks["speed"]["verdict"] == FAIL and checks["speed"]["value"] > sc.V_max
    far = np.array([sc.q_F[0] + 30.0, sc.q_F[1], 0.0])
    checks = _by_id(_fly(small_prop_plan, landing=far))
    assert checks["endpoint"]["verdict"] == FAIL and "landed 30" in checks["endpoint"]["message"]


def test_short_telemetry_is_inconclusive(small_prop_plan):
    profile, t, _, measured = synthetic_flight(small_prop_plan, t_clock=T0)
    keep = t < T0 + 0.5 * profile.T
    track = estimate_track(t[keep], measured[keep], 0.5, 0.8)
    result = verify_flight(small_prop_plan, profile, track, T0)
    assert result["overall"] == INCONCLUSIVE
    assert all(c["verdict"] == INCONCLUSIVE for c in result["checks"])


def test_helpers():
    assert overall_verdict([{"verdict": PASS}, {"verdict": INCONCLUSIVE}]) == INCONCLUSIVE
    assert overall_verdict([{"verdict": FAIL}, {"verdict": INCONCLUSIVE}]) == FAIL
    assert overall_verdict([{"verdict": PASS}]) == PASS
    assert energy_between([0, 1, 2], [0, 10, 30], 0.5, 1.5) == pytest.approx(15.0)
    assert energy_between([0, 1], [0, 10], -1.0, 0.5) is None
    lag = along_track_lag([[9.0, 0.0], [0.0, 0.0]], [[10.0, 0.0], [0.0, 0.0]],
                          np.array([[1.0, 0.0], [1.0, 0.0]]), [2.0, 0.1])
    assert lag[0] == pytest.approx(0.5) and np.isnan(lag[1])
    with pytest.raises(ValueError, match="energy_model"):
        FlightTolerances(energy_model="measured")
    with pytest.raises(ValueError, match="position_m"):
        FlightTolerances(position_m=-1.0)


def test_flown_positions_take_no_relay_disk(small_scenario):
    """The relay's flown position is measured: at the flown positions the bounds take the
    warden's and eavesdropper's disks but not the relay's, so a plan solved with r_R = 3 m and
    flown faithfully keeps the slack its disk bought; with the disk added around the flown
    positions again the jamming bound is the planner's own, weaker one (negative control)."""
    from planner.design import slot_gains
    from planner.plan import solve_plan

    from linksim.flight.flown_path import flown_gains

    plan = solve_plan(small_scenario.replace(r_R=3.0), "prop")
    sc, q = plan.scenario, plan.design.waypoints
    measured, robust = flown_gains(sc, q, None), slot_gains(sc, q)
    assert np.all(measured.RW_robust > robust.RW_robust) and np.all(measured.SR > robust.SR)
    covert = _by_id(_fly(plan))["covertness"]
    assert covert["verdict"] == PASS and covert["value"] < 0.99


def test_timing_counts_only_the_along_track_error_beyond_the_relay_disk():
    """A plan with r_R holds anywhere within r_R of q[n]: an along-track offset inside that disk
    is on time, a larger one late by its excess only; without a dead band every metre counts."""
    waypoints = np.array([[10.0, 0.0], [20.0, 0.0], [30.0, 0.0]])
    directions = np.array([[1.0, 0.0]] * 3)
    speeds = np.array([2.0, 2.0, 0.1])
    flown = waypoints + np.array([[-4.0, 0.0], [-7.0, 3.0], [-7.0, 0.0]])  # behind by 4, 7 and 7 m
    lag = along_track_lag(flown, waypoints, directions, speeds, dead_band_m=5.0)
    assert lag[0] == 0.0 and lag[1] == pytest.approx(1.0) and np.isnan(lag[2])
    plain = along_track_lag(flown, waypoints, directions, speeds)
    assert plain[0] == pytest.approx(2.0) and plain[1] == pytest.approx(3.5)
    ahead = along_track_lag(waypoints + [[8.0, 0.0]] * 3, waypoints, directions, speeds, dead_band_m=5.0)
    assert ahead[0] == pytest.approx(-1.5)
