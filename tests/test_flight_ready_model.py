"""The relay position error r_R and the wind (docs/model.md §13, §14): pins, bounds, energies."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planner import model
from planner.design import Design, Requirement, design_energy, evaluate, slot_gains, violations
from planner.scenario import DEFAULT, ScenarioError, build_scenario
from planner.solvers.alpha import alpha_problem
from planner.plan import solve_plan

PINS = json.loads((Path(__file__).parent / "data" / "design_pins.json").read_text())


def _assert_pinned(plan, pin):
    d = plan.design
    assert d.alpha == pin["alpha"]
    assert d.waypoints.tolist() == pin["waypoints"]
    assert d.P_S.tolist() == pin["P_S"] and d.P_R.tolist() == pin["P_R"]
    assert plan.evaluation().cse == pin["cse"]


@pytest.mark.parametrize("name", ["small-prop", "small-exact-ben1", "small-none-ben2"])
def test_still_air_without_relay_error_is_the_previous_planner_to_the_last_digit(name):
    pin = PINS[name]
    scenario = DEFAULT.replace(**pin["changes"])
    assert scenario.r_R == 0 and scenario.wind == (0.0, 0.0)
    _assert_pinned(solve_plan(scenario, pin["scheme"]), pin)


def test_default_prop_plan_is_pinned(default_plans):
    _assert_pinned(default_plans["prop"], PINS["default-prop"])


def test_a_pin_fails_on_a_changed_plan(small_prop_plan):
    """Negative control: the pin comparison notices a one-ulp change of one waypoint."""
    pin = json.loads(json.dumps(PINS["small-prop"]))
    pin["waypoints"][3][0] = float(np.nextafter(pin["waypoints"][3][0], np.inf))
    _assert_pinned(small_prop_plan, PINS["small-prop"])
    with pytest.raises(AssertionError):
        _assert_pinned(small_prop_plan, pin)


# ------------------------------------------------------------------------- relay error bounds
def _disk_points(rng, center, radius, n):
    r = radius * np.sqrt(rng.random(n))
    t = 2 * np.pi * rng.random(n)
    return np.asarray(center) + np.column_stack([r * np.cos(t), r * np.sin(t)])


@pytest.mark.parametrize("relay", [(360.0, 440.0), (300.0, 470.0), (352.0, 452.0)])
def test_relay_error_bounds_hold_over_both_disks_and_are_reached(relay):
    """Every robust gain with r_R is the exact worst case over the relay's and the node's disks:
    random pairs of points never beat it, and the pair on the line through the centres reaches it."""
    rng = np.random.default_rng(7)
    H, beta0, r_R, r_W = 75.0, 1e-3, 5.0, 15.0
    q = np.asarray(relay)
    q_W = np.asarray(DEFAULT.q_W)
    relays = _disk_points(rng, q, r_R, 20000)
    wardens = _disk_points(rng, q_W, r_W, 20000)
    jam = model.air_to_ground_gain(relays, wardens, H, beta0)
    bound = model.robust_relay_warden_gain(q, q_W, r_W, H, beta0, r_R)
    assert jam.min() >= bound * (1 - 1e-12)
    u = (q - q_W) / np.linalg.norm(q - q_W)
    reached = model.air_to_ground_gain(q + r_R * u, q_W - r_W * u, H, beta0)
    assert reached == pytest.approx(bound, rel=1e-12)

    eaves = model.air_to_ground_gain(relays, wardens, H, beta0)  # the same disks as an eavesdropper's
    assert eaves.max() <= model.robust_relay_eavesdropper_gain(q, q_W, r_W, H, beta0, r_R) * (1 + 1e-12)

    link = model.air_to_ground_gain(relays, DEFAULT.q_S, H, beta0)
    far = model.robust_air_to_ground_gain(q, DEFAULT.q_S, r_R, H, beta0)
    assert link.min() >= far * (1 - 1e-12)
    # negative control: without the relay's disk the bound is beaten by some relay position
    assert jam.min() < model.robust_relay_warden_gain(q, q_W, r_W, H, beta0) * (1 - 1e-6)
    assert link.min() < model.air_to_ground_gain(q, DEFAULT.q_S, H, beta0) * (1 - 1e-6)


def test_zero_relay_error_is_the_paper_bit_for_bit():
    q = np.array([[123.4, 456.7], [350.0, 450.0], [0.0, 0.0]])
    for node in (DEFAULT.q_S, DEFAULT.q_D):
        assert np.array_equal(model.robust_air_to_ground_gain(q, node, 0.0, 75.0, 1e-3),
                              model.air_to_ground_gain(q, node, 75.0, 1e-3))


def test_relay_error_lowers_every_claim_and_the_plan_keeps_them(small_prop_plan):
    sc = small_prop_plan.scenario
    design = small_prop_plan.design
    calm, err = slot_gains(sc, design.waypoints), slot_gains(sc.replace(r_R=5.0), design.waypoints)
    assert np.all(err.SR < calm.SR) and np.all(err.RD < calm.RD)
    assert np.all(err.RW_robust < calm.RW_robust) and np.all(err.RE_robust >= calm.RE_robust)
    assert np.array_equal(slot_gains(sc.replace(r_R=5.0), design.waypoints, relay_error=0.0).SR, calm.SR)
    # the r_R = 0 plan at its covert cap breaks the constraint once the relay may be 5 m off
    assert not violations(sc, design)
    assert any(v.requirement is Requirement.COVERTNESS for v in violations(sc.replace(r_R=5.0), design))
    plan = solve_plan(sc.replace(r_R=5.0), "prop")
    assert not violations(plan.scenario, plan.design)
    assert plan.evaluation().cse < small_prop_plan.evaluation().cse


# ------------------------------------------------------------------------------------ wind
def test_wind_is_validated():
    assert build_scenario(overrides=["wind=2,6"]).wind == (2.0, 6.0)
    with pytest.raises(ScenarioError, match="wind"):
        build_scenario(overrides=["wind=40,40"])
    with pytest.raises(ScenarioError, match="r_R"):
        build_scenario(overrides=["r_R=-1"])


def test_energy_is_taken_at_the_air_speed(small_prop_plan):
    sc, design = small_prop_plan.scenario, small_prop_plan.design
    wind = (3.0, -4.0)
    windy = sc.replace(wind=wind)
    ground = model.segment_velocities(design.waypoints, design.alpha, sc.T, sc.N1, sc.N2)
    durations = model.segment_durations(design.alpha, sc.T, sc.N1, sc.N2)
    for energy_model in ("paper", "exact"):
        power = model.propulsion_power(np.linalg.norm(ground - np.asarray(wind), axis=1), energy_model,
                                       P0=sc.P0, P1=sc.P1, U_tip=sc.U_tip, v0=sc.v0, d0=sc.d0, rho=sc.rho,
                                       s=sc.s, A=sc.A)
        expected = float(np.sum(durations * power))
        assert design_energy(windy, design.waypoints, design.alpha, energy_model) == pytest.approx(expected, rel=1e-12)
        assert design_energy(windy, design.waypoints, design.alpha, energy_model) != pytest.approx(
            design_energy(sc, design.waypoints, design.alpha, energy_model), rel=1e-6)
    assert evaluate(windy, design).energy_exact == pytest.approx(
        design_energy(windy, design.waypoints, design.alpha, "exact"), rel=1e-15)


@pytest.mark.parametrize("energy_model", ["paper", "exact"])
def test_alpha_energy_slope_in_wind_matches_finite_differences(small_prop_plan, energy_model):
    sc = small_prop_plan.scenario.replace(wind=(4.0, 3.0), energy_model=energy_model)
    problem = alpha_problem(sc, small_prop_plan.design, 100.0)
    for a in (0.2, 0.35, 0.6):
        h = 1e-6
        numeric = (problem.energy(a + h) - problem.energy(a - h)) / (2 * h)
        assert problem.energy_slope(a) == pytest.approx(numeric, rel=1e-6)
    design = small_prop_plan.design
    assert problem.energy(design.alpha) == pytest.approx(
        design_energy(sc, design.waypoints, design.alpha, energy_model), rel=1e-12)


def test_wind_aware_plan_spends_less_in_its_wind_than_the_still_air_plan(small_prop_plan):
    """A plan that knows the wind beats the still-air plan flown in that wind (its φ there)."""
    windy = small_prop_plan.scenario.replace(wind=(-6.0, 0.0))  # a headwind on the q_I -> q_F transit
    aware = solve_plan(windy, "prop")
    assert not violations(windy, aware.design)
    unaware = evaluate(windy, small_prop_plan.design)
    assert aware.evaluation().cse > unaware.cse
    assert not violations(windy, small_prop_plan.design)  # the still-air plan is feasible, only worse


def test_flight_ready_recipe(tmp_path, capsys):
    from planner.cli import main
    from planner.plan import load_plan

    small = ["--set", "N1=10", "--set", "N2=10"]
    out = tmp_path / "plan.json"
    assert main(["solve", "--flight-ready", *small, "--set", "wind=2,6", "-o", str(out)]) == 0
    plan = load_plan(out)
    assert (plan.scenario.r_R, plan.scenario.a_max, plan.scenario.wind) == (5.0, 4.0, (2.0, 6.0))
    assert plan.certification["trials"] == 1_000_000 and plan.scenario.covert_margin > 0
    assert "relay position error r_R = 5 m, a_max = 4 m/s²" in capsys.readouterr().out
    out2 = tmp_path / "plan2.json"
    assert main(["solve", "--flight-ready", "--gust", "3", *small, "--set", "r_R=8", "--certify", "100000",
                 "-o", str(out2)]) == 0
    plan2 = load_plan(out2)
    assert (plan2.scenario.r_R, plan2.scenario.a_max) == (8.0, 3.0)  # its own r_R; 2 m/s² reserve
    assert plan2.certification["trials"] == 100_000
    capsys.readouterr()
    for argv, message in ((["--flight-ready", "--gust", "5"], "measured for gusts up to 3"),
                          (["--gust", "1"], "only with --flight-ready"),
                          (["--flight-ready", "--set", "covert_margin=0.1"], "--flight-ready: chooses covert_margin"),
                          (["--flight-ready", "--set", "a_max=1"], "leaves nothing")):
        assert main(["solve", *argv, *small, "-o", str(tmp_path / "bad.json")]) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "bad.json").exists()


def test_flight_recipes():
    from planner.flight_ready import flight_ready_scenario, flight_recipe

    assert flight_recipe(0.0).relay_error == 5.0 and flight_recipe(2.5).relay_error == 10.0
    unlimited = flight_ready_scenario(DEFAULT.replace(a_max=None), 3.0)
    assert (unlimited.a_max, unlimited.r_R) == (3.0, 10.0)  # PX4's 5 m/s² taken as the vehicle's
