"""The robust AO (Algorithm 2) and the three schemes."""

import numpy as np
import pytest

from planner.design import evaluate, violations
from planner.scenario import build_scenario
from planner.solvers import trajectory
from planner.solvers.ao import AOSettings, run_ao
from planner.solvers.options import SolveOptions
from planner.plan import solve_plan
from planner.solvers.schemes import straight_start


def test_default_plans_are_feasible_monotone_and_ordered(default_plans):
    for scheme, plan in default_plans.items():
        assert plan.violations() == [], scheme
        cse = [row["cse"] for row in plan.trace]
        assert all(b >= a for a, b in zip(cse, cse[1:])), scheme
        assert cse[-1] == pytest.approx(plan.evaluation().cse)
        # every attempt without a usable answer was retried (and counted), none was accepted;
        # Clarabel's reduced-accuracy answers are candidates like optimal ones
        if not any("solve failed" in n for n in plan.solver["notes"]):
            failed = sum(s not in ("optimal", "optimal_inaccurate") for s in plan.solver["statuses"])
            assert failed == plan.solver["retries"], scheme
    phi = {k: p.evaluation().cse for k, p in default_plans.items()}
    assert phi["prop"] >= phi["ben1"] >= phi["ben2"] > 0
    # the paper's shape: Prop clearly above both benchmarks, converging within tens of iterations
    assert phi["prop"] > 1.2 * phi["ben1"]
    assert default_plans["ben1"].alpha == 0.5
    assert np.allclose(default_plans["ben2"].waypoints,
                       np.linspace(default_plans["ben2"].waypoints[0], default_plans["ben2"].waypoints[-1],
                                   101))


def test_every_accepted_iterate_is_feasible(small_scenario):
    sc = small_scenario
    res = run_ao(sc, straight_start(sc), AOSettings(keep_history=True))
    assert len(res.history) > 3
    values = [evaluate(sc, d).cse for d in res.history]
    assert all(b >= a for a, b in zip(values, values[1:]))
    for design in res.history:
        assert violations(sc, design) == []
    assert res.converged


@pytest.mark.parametrize("overrides", [
    ("eps=0.001",), ("T=40",), ("r_W=40", "r_E=40"), ("q_W=300,470",), ("energy_model=exact",),
])
def test_prop_never_below_the_benchmarks_on_perturbed_scenarios(overrides):
    sc = build_scenario(overrides=("N1=12", "N2=12") + overrides)
    plans = {s: solve_plan(sc, s) for s in ("prop", "ben1", "ben2")}
    phi = {s: p.evaluation().cse for s, p in plans.items()}
    assert phi["prop"] >= phi["ben1"] - 1e-12
    assert phi["prop"] >= phi["ben2"] - 1e-12
    for p in plans.values():
        assert p.violations() == []


def test_exact_energy_model_plans_and_reports_both_energies(small_scenario):
    sc = small_scenario.replace(energy_model="exact")
    plan = solve_plan(sc, "ben1")
    ev = plan.evaluation()
    assert ev.energy == ev.energy_exact
    assert ev.energy_exact <= ev.energy_paper
    assert plan.violations() == []


def test_failed_solves_keep_the_last_feasible_iterate(small_scenario, monkeypatch):
    # one interior-point iteration cannot reach "optimal": every attempt fails or is inaccurate
    monkeypatch.setattr(trajectory, "RETRY_SETTINGS", ({"max_iter": 1}, {"max_iter": 1, "equilibrate_enable": False}))
    sc = small_scenario
    start = straight_start(sc, 0.5)
    res = run_ao(sc, start, AOSettings(optimize_alpha=False, options=SolveOptions(max_iterations=3)))
    assert res.design.waypoints.tolist() == start.waypoints.tolist()
    assert any("trajectory solve failed" in n for n in res.notes)
    assert res.retries >= 1
    assert all(s != "optimal" for s in res.statuses)
    assert violations(sc, res.design) == []


def test_dpp_and_rebuild_give_the_same_step(small_scenario):
    sc = small_scenario
    design = straight_start(sc)
    phi = evaluate(sc, design).cse
    a = trajectory.TrajectorySCA(sc, "dpp").step(design, phi)
    b = trajectory.TrajectorySCA(sc, "rebuild").step(design, phi)
    assert a.status == b.status == "optimal"
    assert np.allclose(a.waypoints, b.waypoints, atol=1e-4)
    with pytest.raises(ValueError):
        trajectory.TrajectorySCA(sc, "jit")


@pytest.mark.parametrize("changes, joint_power", [({}, True), ({}, False), ({"energy_model": "exact"}, True),
                                                  ({"a_max": None}, True)])
def test_every_compiled_problem_is_dpp(small_scenario, changes, joint_power):
    """Compiled once and re-solved: a formulation that multiplies two parameters would silently
    re-canonicalize on every solve (~10x the cost)."""
    from planner.solvers.flyable import FlyableProjection

    sc = small_scenario.replace(**changes)
    assert trajectory.TrajectorySCA(sc, joint_power=joint_power).problem.is_dpp()
    assert FlyableProjection(sc).problem.is_dpp()


def test_sca_power_option_runs_the_paper_ao(small_scenario):
    closed = solve_plan(small_scenario, "ben1")
    sca = solve_plan(small_scenario, "ben1", SolveOptions(power_method="sca"))
    assert sca.solver["power_method"] == "sca"
    assert sca.violations() == []
    assert sca.evaluation().cse == pytest.approx(closed.evaluation().cse, rel=1e-3)


def test_acceleration_limit_is_met_and_can_be_lifted(default_plans, small_scenario):
    from planner import model
    plan = default_plans["prop"]
    sc = plan.scenario
    acc = model.transition_accelerations(plan.waypoints, plan.alpha, sc.T, sc.N1, sc.N2)
    assert acc.max() <= sc.a_max * (1 + 1e-9)
    # without the limit (the paper as published) the optimum turns harder than a slow vehicle can
    free = solve_plan(small_scenario.replace(a_max=None), "prop")
    acc_free = model.transition_accelerations(free.waypoints, free.alpha, free.scenario.T, free.scenario.N1,
                                              free.scenario.N2)
    limited = solve_plan(small_scenario.replace(a_max=1.5), "prop")
    assert acc_free.max() > limited.scenario.a_max
    assert free.evaluation().cse >= limited.evaluation().cse * 0.98
    assert limited.violations() == [] and free.violations() == []


def test_direct_clarabel_step_is_the_cvxpy_solve_to_the_last_digit(small_scenario):
    """The trajectory step hands Clarabel the numbers directly; cvxpy's own solve of the same
    compiled problem gives the same waypoints bit for bit (and refuses what cvxpy refuses)."""
    from planner.solvers.direct_clarabel import assign_values
    from planner.solvers.trajectory import RETRY_SETTINGS, TrajectorySCA

    for sc in (small_scenario, small_scenario.replace(r_R=5.0, wind=(2.0, 6.0), energy_model="exact")):
        sca = TrajectorySCA(sc, "dpp")
        design = straight_start(sc)
        step = sca.step(design, evaluate(sc, design).cse)
        assign_values(sca.params, sca.values)
        sca.problem.solve(solver="CLARABEL", warm_start=False, canon_backend="COO", **RETRY_SETTINGS[0])
        cvxpy_inner = sca.variables["inner"].value * 100.0
        assert np.array_equal(step.waypoints[1:-1], cvxpy_inner)
        sca.values["g2"] = -sca.values["g2"]
        with pytest.raises(ValueError, match="g2: must be nonnegative"):
            sca.direct.solve(sca.values, {})


def test_large_problems_keep_iterative_refinement_in_the_first_attempt():
    """Up to REFINED_ABOVE_SLOTS the attempts are RETRY_SETTINGS as they are (the plans of every
    committed scenario unchanged); above, only the first attempt's refinement switch differs."""
    small = trajectory.attempt_settings(trajectory.REFINED_ABOVE_SLOTS)
    large = trajectory.attempt_settings(trajectory.REFINED_ABOVE_SLOTS + 1)
    assert small is trajectory.RETRY_SETTINGS and small[0]["iterative_refinement_enable"] is False
    assert large[0] == {**small[0], "iterative_refinement_enable": True} and large[1:] == small[1:]
