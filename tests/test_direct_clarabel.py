"""The DPP compile with cone rows ordered by index arithmetic gives cvxpy's own data, bit for bit."""

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp
from cvxpy import settings as cvxpy_settings

from planner.scenario import DEFAULT
from planner.solvers import direct_clarabel
from planner.solvers.direct_clarabel import DirectClarabel, cone_row_order
from planner.solvers.flyable import FlyableProjection
from planner.solvers.trajectory import CANON_BACKEND, TrajectorySCA


def _differences(problem: cp.Problem, program, seed: int = 0) -> int:
    """How many of (P, q, d, A, b) differ from cvxpy's own compile at three random parameter values."""
    stock = problem.get_problem_data(cp.CLARABEL, enforce_dpp=True, canon_backend=CANON_BACKEND)[0]
    stock = stock[cvxpy_settings.PARAM_PROB]
    rng = np.random.default_rng(seed)
    found = 0
    for _ in range(3):
        values = {p.id: (-1.0 if p.is_nonpos() else 1.0) * rng.uniform(0.1, 2.0, p.shape)
                  for p in problem.parameters()}
        for ours, theirs in zip(program.apply_parameters(values, quad_obj=True),
                                stock.apply_parameters(values, quad_obj=True)):
            if sp.issparse(ours):
                same = (ours.shape == theirs.shape and np.array_equal(ours.indptr, theirs.indptr)
                        and np.array_equal(ours.indices, theirs.indices) and np.array_equal(ours.data, theirs.data))
            else:
                same = np.array_equal(np.asarray(ours), np.asarray(theirs))
            found += not same
    return found


def _compiled(problem: cp.Problem):
    return DirectClarabel(problem, {p.name(): p for p in problem.parameters()}, {}, CANON_BACKEND).program


@pytest.mark.parametrize("changes, joint_power", [
    ({}, True), ({}, False), ({"energy_model": "exact"}, True),
    ({"r_R": 5.0, "wind": (2.0, 6.0)}, True), ({"a_max": None}, False)])
def test_linear_compile_gives_cvxpys_data(changes, joint_power):
    sc = DEFAULT.replace(N1=12, N2=10, **changes)
    for problem in (TrajectorySCA(sc, joint_power=joint_power).problem, FlyableProjection(sc).problem):
        assert _differences(problem, _compiled(problem)) == 0


def test_a_wrong_row_order_is_caught(monkeypatch):
    """Negative control: the comparison sees a cone's rows in the wrong order."""
    sc = DEFAULT.replace(N1=6, N2=6)
    problem = FlyableProjection(sc).problem

    def swapped(constraints):
        order, signs = cone_row_order(constraints)
        return order[::-1].copy(), signs[::-1].copy()

    monkeypatch.setattr(direct_clarabel, "cone_row_order", swapped)
    assert _differences(problem, _compiled(problem)) > 0


def test_other_cones_take_cvxpys_own_ordering():
    """An exponential cone is not reordered by us: cvxpy's own step runs, with its data."""
    x = cp.Variable(3)
    a = cp.Parameter(3, value=np.ones(3))
    problem = cp.Problem(cp.Maximize(cp.sum(cp.log(x)) - a @ x - cp.sum_squares(x)), [cp.norm(x, 2) <= 4, x >= 0.1])
    assert cone_row_order(problem.get_problem_data(cp.CLARABEL)[0]["param_prob"].constraints) is None
    assert _differences(problem, _compiled(problem)) == 0


def _data_differences(direct: DirectClarabel, seed: int = 1) -> int:
    """How many of (P, q, A, b) the data map gives differently from cvxpy's ``apply_parameters``
    followed by what cvxpy's Clarabel interface does to them (P's upper triangle, A negated)."""
    rng = np.random.default_rng(seed)
    found = 0
    for _ in range(3):
        values = {p.id: (-1.0 if p.is_nonpos() else 1.0) * rng.uniform(0.1, 2.0, p.shape)
                  for p in direct.params.values()}
        P, q, _, A, b = direct.program.apply_parameters(values, quad_obj=True)
        for ours, theirs in zip(direct.data_map(values), (sp.triu(P).tocsc(), q, -A, b)):
            if sp.issparse(ours):
                found += not (np.array_equal(ours.indptr, theirs.indptr) and np.array_equal(ours.indices, theirs.indices)
                              and np.array_equal(ours.data, theirs.data))
            else:
                found += not np.array_equal(ours, theirs)
    return found


@pytest.mark.parametrize("changes", [{}, {"r_R": 5.0, "wind": (2.0, 6.0), "energy_model": "exact"}])
def test_the_data_map_gives_cvxpys_numbers(changes):
    sc = DEFAULT.replace(N1=12, N2=10, **changes)
    for direct in (TrajectorySCA(sc).direct, FlyableProjection(sc).direct):
        assert _data_differences(direct) == 0
    # negative control: the offsets b put on the wrong rows are seen
    direct = TrajectorySCA(sc).direct
    direct.data_map.b_rows = direct.data_map.b_rows[::-1].copy()
    assert _data_differences(direct) > 0
