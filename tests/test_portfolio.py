"""Prop's start portfolio and the steps that let the AO reach better plans.

The joint power-trajectory step, the re-timed α step, the orbit start, the flyable projection,
the rounds of the portfolio and the parallel run, each on the small scenario (N = 20) to stay fast.
"""

import numpy as np
import pytest

from planner import model
from planner.design import Requirement, evaluate, slot_gains, violations
from planner.solvers import ao, initial, portfolio
from planner.solvers.ao import AOSettings, run_ao
from planner.solvers.options import SolveOptions
from planner.solvers.flyable import flyable_trajectory
from planner.solvers.power import closed_form_powers
from planner.plan import solve_plan
from planner.solvers.schemes import straight_start
from planner.solvers.trajectory import LENGTH_UNIT, TrajectorySCA


def _phase1_distance_to_warden(scenario, waypoints):
    return np.linalg.norm(np.asarray(waypoints)[1:scenario.N1 + 1] - np.asarray(scenario.q_W), axis=1)


def test_joint_step_lower_bounds_the_phase1_rate_and_is_tight(small_scenario):
    """The tangent plane of R1 = log(1 + γ/(u ν)) under-estimates the rate at the closed-form
    covert power everywhere and equals it at the linearization point."""
    sc = small_scenario
    sca = TrajectorySCA(sc, joint_power=True)
    design = straight_start(sc, 0.4)
    sca._set_parameters(design, evaluate(sc, design).cse)
    p = sca.values
    rng = np.random.default_rng(3)
    P_J_bar = model.jamming_power_in_rate(sc.P_J_max, sc.jam_in_rate)
    L = LENGTH_UNIT

    def surrogate_and_true(waypoints):
        q = np.asarray(waypoints)[1:sc.N1 + 1] / L
        u = np.maximum((np.linalg.norm(q - sca.q_W, axis=1) + sca.r_W) ** 2 + sca.H2, p["u_min"])
        nu = np.sum((q - sca.q_S) ** 2, axis=1) + sca.H2
        bound = p["r1_u"] @ u + p["r1_nu"] @ nu + p["c1"]
        P_S, _ = closed_form_powers(sc, waypoints)
        rate = model.phase1_rate_lower_bound(P_S, slot_gains(sc, waypoints).SR, P_J_bar, sc.psi, sc.sigma2, 1.0)
        return bound, float(np.sum(rate) * np.log(2.0))  # nat/s/Hz, as the step's t1

    bound, true = surrogate_and_true(design.waypoints)
    assert bound == pytest.approx(true, rel=1e-9)
    for _ in range(20):
        moved = design.waypoints + rng.normal(scale=60.0, size=design.waypoints.shape)
        bound, true = surrogate_and_true(moved)
        assert bound <= true + 1e-9


def test_phase2_minorant_lower_bounds_the_secrecy_rate_and_is_tight(small_scenario):
    """Our step's phase-2 surrogate (concave logs by log z >= log z0 + 1 - z0/z, convex ones by
    their tangents, the eavesdropper distance by its linearization) under-estimates Σ R2^sec
    everywhere and equals it at the current trajectory; it needs no exponential cone, which the
    paper's step (exact logs) does."""
    sc = small_scenario.replace(r_E=10.0)
    sca = TrajectorySCA(sc, joint_power=True)
    design = straight_start(sc, 0.4)
    sca._set_parameters(design, evaluate(sc, design).cse)
    p = sca.values
    L = LENGTH_UNIT
    g2 = p["g2"]

    def surrogate_and_true(waypoints):
        q2 = np.asarray(waypoints)[sc.N1 + 1:] / L
        kappa = np.sum((q2 - sca.q_D) ** 2, axis=1) + sca.H2
        varpi = np.sum(p["F_slope"] * q2, axis=1) + p["F_const"] + sca.H2
        excess = np.maximum(np.linalg.norm(q2 - sca.q_E, axis=1) - sca.r_E, 0.0)
        true = np.sum(np.log1p(g2 / kappa) - np.log1p(g2 / (excess**2 + sca.H2)))
        if np.any(varpi <= 0):
            return None, true
        bound = (-np.sum(p["z_kappa"] / (kappa + g2)) - np.sum(p["z_varpi"] / varpi)
                 - p["w_kappa"] @ kappa - p["w_varpi"] @ varpi + p["c2"])
        return bound, true

    bound, true = surrogate_and_true(design.waypoints)
    assert bound == pytest.approx(true, rel=1e-9)
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(30):
        bound, true = surrogate_and_true(design.waypoints + rng.normal(scale=60.0, size=design.waypoints.shape))
        if bound is not None:
            assert bound <= true + 1e-9
            checked += 1
    assert checked >= 20
    dims = lambda s: s.problem.get_problem_data("CLARABEL")[0]["dims"]  # noqa: E731
    assert dims(sca).exp == 0
    assert dims(TrajectorySCA(sc, joint_power=False)).exp == 2 * sc.N2 + sc.N1  # the paper's logs


def test_extrapolation_is_made_flyable_where_it_overshoots_the_acceleration_limit(small_scenario):
    """Under a tight a_max the over-relaxed steps overshoot the limit; made flyable, some of them
    raise φ, and every candidate offered that way meets every constraint."""
    sc = small_scenario.replace(a_max=3.0)
    run = run_ao(sc, straight_start(sc, 0.4), AOSettings(optimize_alpha=False, options=SolveOptions(max_iterations=12),
                                                   keep_history=True))
    made_flyable, improving = 0, 0
    for before, after in zip(run.history, run.history[1:]):
        phi = evaluate(sc, after).cse

        def offered(candidate, what, note=True, new_phi=None):
            nonlocal made_flyable, improving
            if what.endswith("(made flyable)"):
                assert violations(sc, candidate) == []
                made_flyable += 1
                improving += evaluate(sc, candidate).cse > phi
            return False  # see every candidate

        timing, offered_before = ao.AOResult(design=after, cse=phi, trace=[]), made_flyable
        ao._extrapolate(sc, before, after, phi, True, offered, timing)
        # the projections' solver time is counted
        assert (timing.solver_time > 0) == (made_flyable > offered_before)
    assert made_flyable > 0 and improving > 0
    # only speed and acceleration violations are repaired that way
    good = run.design
    assert not ao._only_flight_limits(sc, good)
    assert not ao._only_flight_limits(sc, good.with_(P_S=good.P_S * 0 + 2 * sc.P_S_max))


def test_joint_step_lets_phase1_leave_the_warden_where_the_paper_step_cannot(small_scenario):
    """With P_S at its covert cap the paper's cone is |q[n] - q̂_W| <= its current value: phase 1
    can only move toward W (the ratchet). The joint step moves P_S with q, so it can leave."""
    sc = small_scenario.replace(a_max=None)
    # phase 1 ends over q̂_W, away from S: moving toward S pays, at the price of distance to W
    waypoints = initial.two_phase_path(sc, [sc.q_I, sc.q_W], [sc.q_W, sc.q_F])
    P_S, P_R = closed_form_powers(sc, waypoints)
    start = straight_start(sc, 0.4).with_(waypoints=waypoints, P_S=P_S, P_R=P_R)
    assert violations(sc, start) == []
    phi = evaluate(sc, start).cse
    before = _phase1_distance_to_warden(sc, start.waypoints)
    held = TrajectorySCA(sc, joint_power=False).step(start, phi)
    joint = TrajectorySCA(sc, joint_power=True).step(start, phi)
    assert held.waypoints is not None and joint.waypoints is not None
    assert np.max(_phase1_distance_to_warden(sc, held.waypoints) - before) <= 1e-3  # the ratchet
    assert np.max(_phase1_distance_to_warden(sc, joint.waypoints) - before) > 1.0  # broken


def test_retimed_alpha_step_moves_alpha_the_acceleration_limit_holds(small_scenario):
    sc = small_scenario.replace(a_max=2.0)
    held = run_ao(sc, straight_start(sc, 0.5), AOSettings(optimize_alpha=False, options=SolveOptions(max_iterations=15)))
    result = ao.AOResult(design=held.design, cse=held.cse, trace=[])
    target = 0.3
    candidates = list(ao._retimed(sc, held.design, target, held.cse, TrajectorySCA(sc), result))
    assert candidates, "no re-timed candidate was feasible"
    for c in candidates:
        assert violations(sc, c) == []
        assert target <= c.alpha < held.design.alpha
    # the plain α step cannot move α this far: the held trajectory's turns are at the limit
    moved = held.design.with_(alpha=candidates[0].alpha)
    assert any(v.requirement is Requirement.ACCELERATION for v in violations(sc, moved))
    assert result.retimed_solves == len(ao.RETIME_FRACTIONS) or len(candidates) < len(ao.RETIME_FRACTIONS)


def test_flyable_projection_restores_the_limits_and_keeps_a_flyable_target(small_scenario):
    sc = small_scenario.replace(a_max=3.0)
    rng = np.random.default_rng(7)
    target = straight_start(sc, 0.4).waypoints + rng.normal(scale=40.0, size=(sc.N + 1, 2))
    target[0], target[-1] = sc.q_I, sc.q_F
    assert violations(sc, straight_start(sc, 0.4).with_(waypoints=target))  # the target is not flyable
    fixed = flyable_trajectory(sc, target, 0.4)
    P_S, P_R = closed_form_powers(sc, fixed)
    assert violations(sc, straight_start(sc, 0.4).with_(waypoints=fixed, P_S=P_S, P_R=P_R)) == []
    flyable = straight_start(sc, 0.4).waypoints
    np.testing.assert_allclose(flyable_trajectory(sc, flyable, 0.4), flyable, atol=1e-3)


def test_orbit_start_circles_the_destination_within_the_limits(default_scenario):
    sc = default_scenario
    start = portfolio.orbit_start(sc, initial.source_bow(sc), 0.25)
    assert start is not None and violations(sc, start) == []
    d = np.linalg.norm(start.waypoints[sc.N1 + 1:] - np.asarray(sc.q_D), axis=1)
    v = model.minimum_power_speed(sc.energy_model, **{k: getattr(sc, k) for k in
                                                      ("P0", "P1", "U_tip", "v0", "d0", "rho", "s", "A")})
    radius = v**2 / sc.a_max
    on_circle = np.abs(d - radius) < 0.25 * radius
    assert on_circle.sum() >= sc.N2 // 3  # a good part of phase 2 flies the orbit
    speeds = model.segment_speeds(start.waypoints, start.alpha, sc.T, sc.N1, sc.N2)[sc.N1:]
    assert np.median(speeds[sc.N1 // 2:]) == pytest.approx(v, rel=0.2)


def test_characteristic_speeds_of_the_exact_model(default_scenario):
    c = {k: getattr(default_scenario, k) for k in ("P0", "P1", "U_tip", "v0", "d0", "rho", "s", "A")}
    v_end = model.minimum_power_speed("exact", **c)
    assert v_end == pytest.approx(10.21, abs=0.02)
    assert float(model.propulsion_power_exact(v_end, **c)) == pytest.approx(126.0, abs=0.02)
    v_range = model.maximum_range_speed("exact", **c)
    assert v_range > v_end
    power = lambda v: float(model.propulsion_power_exact(v, **c)) / v  # noqa: E731
    assert power(v_range) <= min(power(v_range * 0.95), power(v_range * 1.05))


def test_prop_is_identical_for_any_number_of_workers(small_scenario):
    one = solve_plan(small_scenario, "prop", SolveOptions(workers=1))
    two = solve_plan(small_scenario, "prop", SolveOptions(workers=2))
    np.testing.assert_array_equal(one.waypoints, two.waypoints)
    assert one.alpha == two.alpha
    assert [s["start"] for s in one.starts] == [s["start"] for s in two.starts]


def test_prop_is_not_below_ben1_at_any_held_alpha_nor_below_a_warm_start(small_scenario):
    prop = solve_plan(small_scenario, "prop").evaluation().cse
    for alpha in sorted(set(portfolio.HOLD_ALPHAS) | {0.5}):
        assert prop >= solve_plan(small_scenario, "ben1", SolveOptions(ben1_alpha=alpha)).evaluation().cse * (1 - 1e-9), alpha
    # a caller's better design, given as a warm start, is never lost
    better = solve_plan(small_scenario, "prop", SolveOptions(max_iterations=60))
    warmed = solve_plan(small_scenario.replace(eps=0.02), "prop", warm_start=better.design)
    assert warmed.evaluation().cse >= evaluate(small_scenario.replace(eps=0.02), better.design).cse
    assert "warm" in [s["start"] for s in warmed.starts]


def test_every_start_runs_to_convergence_and_the_best_is_kept(small_scenario):
    plan = solve_plan(small_scenario, "prop")
    starts = [s for s in plan.starts if s["start"] != "ben2"]
    assert all(s["converged"] for s in starts)
    # the grafts are those of the best converged starts (the source bow, already on the orbit, has none)
    grafts = [s["start"] for s in starts if s["start"].startswith("orbit after")]
    roots = sorted((s for s in starts if not s["start"].startswith("orbit after") and s["start"] != "source bow"),
                   key=lambda s: -s["cse"])
    assert grafts == [f"orbit after {s['start']}" for s in roots[:len(grafts)]]
    assert 0 < len(grafts) <= portfolio.GRAFTS
    used = [s for s in starts if s["used"]]
    assert len(used) == 1 and used[0]["cse"] == max(s["cse"] for s in starts)
    assert plan.evaluation().cse == pytest.approx(used[0]["cse"], rel=1e-12)


def test_the_no_longer_needed_all_starts_flag_is_accepted_and_says_so(tmp_path, capsys):
    from planner.cli import main

    out = tmp_path / "plan.json"
    assert main(["solve", "--scheme", "ben2", "--all-starts", "-o", str(out)]) == 0
    assert "no longer needed" in capsys.readouterr().err
    assert out.exists()


#: Regression pins (small N = 20): Prop's φ on points of the quality table, just below what the
#: planner reaches there (112.15, 112.15, 79.19, 77.60 bit/s/J). Prop must not fall below them.
PINS = [
    ({"a_max": None}, 112.0),
    ({}, 112.0),
    ({"T": 150.0}, 79.0),
    ({"T": 150.0, "a_max": None}, 77.4),
]


@pytest.mark.parametrize("changes, floor", PINS)
def test_regression_pins(small_scenario, changes, floor):
    assert solve_plan(small_scenario.replace(**changes), "prop").evaluation().cse >= floor
