"""A DPP-compiled cvxpy problem handed to Clarabel directly: new numbers in, the variables out.

cvxpy compiles a DPP problem once into a map from its parameters to the cone program's data
(A, b, q, P). Re-solving through ``Problem.solve`` then still validates every parameter value,
runs the solving chain, builds the solver and unpacks every variable: about half the cost of a
trajectory step at N = 100 besides Clarabel's own solve. This module keeps cvxpy's compile and
applies its parameter-to-data map itself (:class:`ConeDataMap`: the products
:meth:`ParamConeProg.apply_parameters` computes, into sparsity patterns cut once): the same data,
cones and settings reach Clarabel as through ``solve``, so the answers are the same to the last
digit, and only the variables asked for are read back from Clarabel's x.

The compile itself is cvxpy's, with one step replaced: ordering each cone's rows the way the
solver wants them (t before x in a second-order cone). cvxpy does it by multiplying its
parameter tensor, reshaped to (rows) x (variables x parameters) columns, by a permutation
matrix, which costs ~N² at N slots (0.75 s at N = 200, 3.6 s at 400). The permutation only
moves rows, so :class:`_ClarabelLinearCompile` moves the tensor's row indices instead, in
~N; the tensor, and so every number Clarabel gets, is the same.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from cvxpy import settings as cvxpy_settings
from cvxpy.constraints import SOC, NonNeg, Zero
from cvxpy.reductions.dcp2cone.cone_matrix_stuffing import ParamConeProg
from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL, dims_to_solver_cones
from cvxpy.reductions.solvers.conic_solvers.conic_solver import ConicSolver


@dataclass(frozen=True)
class DirectSolution:
    """One Clarabel solve: cvxpy's name of its status, the requested variables (None unless the
    status is ``optimal`` or ``optimal_inaccurate``) and the CPU time spent inside Clarabel (its
    setup and its solve, in this process: a busy machine's waiting is not counted), s."""

    status: str
    values: dict[str, np.ndarray] | None
    clarabel_time: float


def assign_values(params: dict[str, cp.Parameter], values: dict) -> None:
    """Set each named Parameter's ``value`` (validated by cvxpy) for a solve through cvxpy."""
    for name, param in params.items():
        param.value = values[name]


def cone_row_order(constraints) -> tuple[np.ndarray, np.ndarray] | None:
    """Where each stacked constraint row goes in the solver's order, and its sign: a Zero's rows
    negated, a NonNeg's kept, an SOC's (t; X column by column) interleaved as t[i], X[:, i]
    (what cvxpy's ``ConicSolver.format_constraints`` builds as a permutation matrix); None when
    another cone appears."""
    order, signs, offset = [], [], 0
    for constraint in constraints:
        height = sum(arg.size for arg in constraint.args)
        if type(constraint) in (Zero, NonNeg):
            order.append(offset + np.arange(height))
            signs.append(np.full(height, -1.0 if type(constraint) is Zero else 1.0))
        elif type(constraint) is SOC:
            cones = constraint.args[0].size
            x_dim = constraint.args[1].shape[0] if constraint.args[1].shape else 1
            starts = np.arange(cones) * (x_dim + 1)
            order.append(offset + np.concatenate([starts, (starts[:, None] + 1 + np.arange(x_dim)).ravel()]))
            signs.append(np.ones(height))
        else:
            return None
        offset += height
    return np.concatenate(order), np.concatenate(signs)


class _ClarabelLinearCompile(CLARABEL):
    """cvxpy's Clarabel interface with the cone-row ordering done on the tensor's indices."""

    def name(self):
        return "CLARABEL (rows ordered in linear time)"  # cvxpy refuses a custom solver's own name

    @classmethod
    def format_constraints(cls, problem, exp_cone_order):
        found = cone_row_order(problem.constraints)
        if found is None:
            return super().format_constraints(problem, exp_cone_order)
        order, signs = found
        # the tensor's rows enumerate (constraint row, variable column + 1) in Fortran order
        tensor = problem.A.tocoo()
        rows = np.int64(order.size)
        rest, row = np.divmod(tensor.row.astype(np.int64), rows)
        moved = sp.coo_array((tensor.data * signs[row], (order[row] + rows * rest, tensor.col)),
                             shape=tensor.shape)
        return ParamConeProg(problem.q, problem.x, moved, problem.variables, problem.var_id_to_col,
                             problem.constraints, problem.parameters, problem.param_id_to_col, P=problem.P,
                             formatted=True, lower_bounds=problem.lower_bounds,
                             upper_bounds=problem.upper_bounds, lb_tensor=problem.lb_tensor,
                             ub_tensor=problem.ub_tensor, dir_cones=problem.dir_cones)


class DirectClarabel:
    """``problem`` (DPP) compiled once; :meth:`solve` maps parameter values to Clarabel's data."""

    def __init__(self, problem: cp.Problem, params: dict[str, cp.Parameter], variables: dict[str, cp.Variable],
                 canon_backend: str | None = None):
        data, _, _ = problem.get_problem_data(_ClarabelLinearCompile(), enforce_dpp=True,
                                              canon_backend=canon_backend)
        self.program = data[cvxpy_settings.PARAM_PROB]
        self.quadratic = cvxpy_settings.P in data
        self.cones = dims_to_solver_cones(data[ConicSolver.DIMS])
        self.params = params
        self.nonneg = {name for name, param in params.items() if param.is_nonneg()}
        missing = {param.id for param in problem.parameters()} - {param.id for param in params.values()}
        if missing:
            raise ValueError(f"DirectClarabel: {len(missing)} parameter(s) of the problem are not named")
        self.columns = {name: (self.program.var_id_to_col[var.id], var.shape) for name, var in variables.items()}
        self.data_map = ConeDataMap(self.program, self.quadratic)

    def _data(self, values: dict):
        """(P, q, A, b) at ``values``, as cvxpy's conic interface and Clarabel's build them."""
        by_id = {}
        for name, param in self.params.items():
            value = np.asarray(values[name], dtype=float)
            if value.shape != param.shape:
                raise ValueError(f"parameter {name}: shape {value.shape}, expected {param.shape}")
            if name in self.nonneg and np.any(value < 0):  # what cvxpy's value setter refuses
                raise ValueError(f"parameter {name}: must be nonnegative")
            by_id[param.id] = value
        return self.data_map(by_id)

    def solve(self, values: dict, options: dict) -> DirectSolution:
        """Solve at the parameter ``values`` (by name) with Clarabel ``options`` (setting names)."""
        import clarabel

        P, q, A, b = self._data(values)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for name, value in options.items():
            setattr(settings, name, value)
        t0 = time.process_time()
        solution = clarabel.DefaultSolver(P, q, A, b, self.cones, settings).solve()
        inside = time.process_time() - t0
        status = CLARABEL.STATUS_MAP.get(str(solution.status), cp.SOLVER_ERROR)
        if status == cp.SOLVER_ERROR:  # as the cvxpy path records a raised SolverError
            status = f"solver_error ({cp.CLARABEL})"
        values_out = None
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            x = np.asarray(solution.x)
            values_out = {name: x[col:col + int(np.prod(shape))].reshape(shape, order="F")
                          for name, (col, shape) in self.columns.items()}
        return DirectSolution(status, values_out, inside)


class ConeDataMap:
    """A compiled program's parameter-to-data map applied with one sparse product per matrix.

    :meth:`ParamConeProg.apply_parameters` computes the same products, then builds, slices and
    converts scipy matrices with their checks (about 2 ms at N = 100, as much as a third of
    Clarabel's own setup); Clarabel's interface then keeps P's upper triangle and negates A.
    The sparsity patterns do not change between solves, so they are cut once here and each
    solve only fills in the values: the same numbers in the same order.
    """

    def __init__(self, program, quadratic: bool):
        self.size = program.total_param_size + 1
        self.slots = [(pid, col, program.param_id_to_size.get(pid))
                      for pid, col in program.param_id_to_col.items()]
        self.q_tensor, self.n = program.q.tocsr(), program.x.size
        program.reduced_A.cache()
        self.A_tensor = program.reduced_A.reduced_mat
        indices, indptr, (rows, _) = program.reduced_A.problem_data_index
        self.A_end = indptr[-2]  # the last column holds b
        self.A_pattern = (indices[:self.A_end], indptr[:-1], (rows, self.n))
        self.b_rows, self.rows = indices[self.A_end:], rows
        self.P_tensor = None
        if quadratic:
            program.reduced_P.cache()
            self.P_tensor = program.reduced_P.reduced_mat
            indices, indptr, _ = program.reduced_P.problem_data_index
            columns = np.repeat(np.arange(indptr.size - 1), np.diff(indptr))
            self.P_upper = indices <= columns
            counts = np.bincount(columns[self.P_upper], minlength=self.n)
            self.P_pattern = (indices[self.P_upper], np.concatenate([[0], np.cumsum(counts)]), (self.n, self.n))

    def __call__(self, by_id: dict):
        """(upper triangle of P, q, -A, b) at the parameter values ``by_id`` (by parameter id)."""
        vec = np.zeros(self.size)
        for pid, col, size in self.slots:
            if size is None:  # cvxpy's constant offset
                vec[col] = 1.0
            else:
                vec[col:col + size] = by_id[pid].flatten(order="F")
        q = self.q_tensor @ vec
        flat = self.A_tensor @ vec
        A = sp.csc_array((-flat[:self.A_end], *self.A_pattern[:2]), shape=self.A_pattern[2])
        b = np.zeros(self.rows)
        b[self.b_rows] = flat[self.A_end:]
        if self.P_tensor is None:
            P = sp.csc_array((self.n, self.n))
        else:
            P = sp.csc_array(((self.P_tensor @ vec)[self.P_upper], *self.P_pattern[:2]), shape=self.P_pattern[2])
        return P, q[:self.n], A, b
