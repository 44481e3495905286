"""PDSA (Algorithm 1) against an exact bounded 1-D maximization (docs/model.md §8.4)."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from planner.design import propulsion_constants
from planner.scenario import DEFAULT
from planner.solvers.alpha import AlphaProblem, alpha_problem, pdsa

PROP = propulsion_constants(DEFAULT)


def exact_alpha(problem: AlphaProblem) -> float:
    """Reference maximizer of f on [β1, 1-β2] by bounded scalar search."""
    lo, hi = problem.beta1, 1 - problem.beta2
    if hi - lo < 1e-12:
        return lo
    res = minimize_scalar(lambda a: -problem.objective(a), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-12, "maxiter": 500})
    return max([lo, hi, float(res.x)], key=problem.objective)


def random_problem(rng, energy_model):
    N1, N2 = rng.integers(1, 40, size=2)
    T, V = rng.uniform(20, 200), rng.uniform(10, 60)
    # segment lengths such that β1 + β2 < 1 (a feasible α exists)
    budget = rng.uniform(0.05, 0.95)
    share = rng.uniform(0.05, 0.95)
    lengths = np.concatenate([
        rng.uniform(0.2, 1.0, N1) * budget * share * T * V / N1,
        rng.uniform(0.2, 1.0, N2) * budget * (1 - share) * T * V / N2,
    ])
    scale = 10 ** rng.uniform(4, 7)
    rho1, rho2 = rng.uniform(0, 1, 2) * scale
    phi = 10 ** rng.uniform(-1, 3) * rng.choice([1.0, 0.0], p=[0.95, 0.05])
    return AlphaProblem(rho1=rho1, rho2=rho2, phi=phi, lengths=lengths, N1=int(N1), N2=int(N2), T=T,
                        V_max=V, energy_model=energy_model, propulsion=PROP)


@pytest.mark.parametrize("energy_model", ["paper", "exact"])
def test_pdsa_equals_exact_maximization(energy_model):
    rng = np.random.default_rng(20261214)
    for _ in range(150):
        prob = random_problem(rng, energy_model)
        a_pdsa, a_ref = pdsa(prob), exact_alpha(prob)
        lo, hi = prob.beta1, 1 - prob.beta2
        assert lo - 1e-12 <= a_pdsa <= hi + 1e-12
        f_pdsa, f_ref = prob.objective(a_pdsa), prob.objective(a_ref)
        scale = max(abs(f_ref), prob.rho1, prob.rho2, 1.0)
        assert f_pdsa >= f_ref - 1e-9 * scale, (prob, a_pdsa, a_ref)


def test_pdsa_branches_are_all_exercised():
    """The random instances above reach the boundary and interior cases, not just one branch."""
    rng = np.random.default_rng(7)
    kinds = set()
    for _ in range(300):
        prob = random_problem(rng, "paper")
        a = pdsa(prob)
        lo, hi = prob.beta1, 1 - prob.beta2
        kinds.add("lower" if abs(a - lo) < 1e-9 else "upper" if abs(a - hi) < 1e-9 else "interior")
    assert kinds == {"lower", "upper", "interior"}


def test_pdsa_fixes_the_papers_missing_cap():
    """α̂1 >= 1-β2, α̂2 in [β1, 1-β2) and α̂3 > 1-β2: the paper's branch would return α̂3 > 1-β2."""
    rng = np.random.default_rng(1)
    hits = 0
    for _ in range(1100):  # seed 1 reaches such an instance at draw 1034
        prob = random_problem(rng, "paper")
        if prob.rho1 + prob.rho2 <= 0:
            continue
        upper = 1 - prob.beta2
        a1, a3 = prob._root(prob.rho1), prob._root(-prob.rho2)
        a2 = prob.rho2 / (prob.rho1 + prob.rho2)
        if (a1 >= upper and upper * prob.rho1 > prob.beta2 * prob.rho2
                and prob.beta1 <= a2 < upper and a3 > upper):
            hits += 1
            assert pdsa(prob) == pytest.approx(upper)
            assert prob.objective(pdsa(prob)) >= prob.objective(exact_alpha(prob)) - 1e-9 * prob.rho2
    assert hits >= 1


def test_alpha_problem_on_a_plan(small_prop_plan):
    plan = small_prop_plan
    prob = alpha_problem(plan.scenario, plan.design, plan.evaluation().cse)
    # at the converged plan, PDSA does not move α by more than the AO tolerance allows
    assert prob.objective(pdsa(prob)) >= prob.objective(plan.alpha) - 1e-6
    # energy slope agrees with a finite difference of the energy
    h = 1e-7
    fd = (prob.energy(plan.alpha + h) - prob.energy(plan.alpha - h)) / (2 * h)
    assert prob.energy_slope(plan.alpha) == pytest.approx(fd, rel=1e-5)
