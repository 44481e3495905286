"""What a plan asks of the vehicle's dynamics, and a reference the vehicle can actually follow.

The planner's model (docs/model.md §1) flies each segment at constant speed and changes
velocity instantly at every waypoint. A multicopter has an acceleration limit a_max (PX4's
MPC_ACC_HOR_MAX, 5 m/s² by default; our mock's ``--accel``), so a plan whose velocity jumps
by Δv at a waypoint cannot be followed exactly there.

:func:`planner.model.waypoint_accelerations` (the planner's own definition, bounded by its
``a_max``) is the acceleration a plan implies at each interior waypoint,
|v_{n+1} - v_n| / ((δ_n + δ_{n+1}) / 2): where it exceeds a_max the plan itself is not flyable
as drawn, whatever the bridge does.

:func:`shape_reference` is the offboard reference: the trajectory on a grid of ``dt`` (s) over
the schedule that respects |acceleration| <= a_max and |speed| <= V_max and passes as close as
possible to every slot point q[n] at its time t_n (it minimizes the largest distance, then the
mean square). It is a second-order cone program solved with Clarabel through cvxpy, written in
deviations from the plan's piecewise-linear path (metres, O(1)) so it is well scaled. Only a
path without any velocity jump (a straight constant-speed plan) is returned unchanged
(deviation 0). A plan within a_max in the planner's sense is *not* such a path: its waypoint
acceleration is the jump averaged over two slots, while the piecewise-linear path changes
velocity at one instant. Streamed unshaped, the vehicle starts each turn late and, where the
turns need most of its acceleration, never catches up (measured on the mock: the default
scenario solved with a_max = 4, flown at 5 m/s² in calm air, 66.6 m off at slot 76 unshaped,
1.1 m shaped). Otherwise the deviation is the least any vehicle with that limit can achieve, and
the flight checks still compare the flown path with the *plan's* points.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from linksim.flight.mission_builder import FlightProfile, reference_state
from planner.model import waypoint_accelerations


#: Relative excess over the limits that a solution reported as inaccurate may have and still be
#: used (Clarabel stops short of its tolerances on some well-posed shapings, e.g. the small Prop
#: plan at 3 m/s², whose answer meets the limits to 1e-6).
LIMIT_RTOL = 1e-3

#: Waypoint accelerations (m/s²) at or below this are no velocity jump: the piecewise-linear
#: path itself is flyable (a straight constant-speed plan, up to rounding).
NO_JUMP_MPS2 = 1e-9


@dataclass(frozen=True)
class ShapedReference:
    """A dynamically feasible reference over the schedule (plan coordinates, s from q[0])."""

    t: np.ndarray  # (K+1,) grid, 0..T
    position: np.ndarray  # (K+1, 2) m
    accel_limit: float  # m/s²
    max_deviation_m: float  # largest distance to q[n] at t_n
    status: str  # solver status, or "feasible as planned"

    @property
    def peak_accel(self) -> float:
        """The largest acceleration the reference asks for (finite differences on its grid), m/s²."""
        return peak_accel(self.position, self.t[1] - self.t[0])

    def state(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """Position (2,) and velocity (2,) at schedule time ``tau`` in [0, T]."""
        k = int(np.clip(np.searchsorted(self.t, tau, side="right") - 1, 0, len(self.t) - 2))
        h = self.t[k + 1] - self.t[k]
        f = (tau - self.t[k]) / h
        vel = (self.position[k + 1] - self.position[k]) / h
        return self.position[k] + f * (self.position[k + 1] - self.position[k]), vel


def reference_accel_limit(vehicle_accel: float, fraction: float, plan_accel: float | None) -> float:
    """The acceleration (m/s²) the offboard reference may use: ``fraction`` of the vehicle's,
    and never more than the plan's own a_max (None: unbounded). The plan's budget is binding
    because what it leaves of the vehicle's acceleration is the authority for disturbances:
    the flight-ready plan for a wind of (2, 6) m/s solved at a_max = 3 for a 5 m/s² vehicle,
    its reference shaped to 4 m/s² (and peaking there), strayed 7-14 m in gusts of 3 m/s over 6
    seeds; shaped to 3 m/s², 6-9 m (0.7 m further from the plan's points in calm air)."""
    limit = fraction * vehicle_accel
    return limit if plan_accel is None else min(limit, float(plan_accel))


def _interpolation_matrix(grid: np.ndarray, times: np.ndarray):
    """Sparse (len(times), len(grid)) linear interpolation weights."""
    import scipy.sparse as sp

    k = np.clip(np.searchsorted(grid, times, side="right") - 1, 0, len(grid) - 2)
    f = (times - grid[k]) / (grid[k + 1] - grid[k])
    rows = np.concatenate([np.arange(len(times)), np.arange(len(times))])
    cols = np.concatenate([k, k + 1])
    return sp.csr_matrix((np.concatenate([1 - f, f]), (rows, cols)), shape=(len(times), len(grid)))


def shape_reference(profile: FlightProfile, accel_limit: float, speed_limit: float,
                    dt: float = 0.1) -> ShapedReference:
    """The closest reference to the plan's slot points that a vehicle limited to ``accel_limit``
    (m/s²) and ``speed_limit`` (m/s) can follow (see the module docstring)."""
    import cvxpy as cp
    import scipy.sparse as sp

    T = profile.T
    K = max(int(np.ceil(T / dt)), 2)
    grid = np.linspace(0.0, T, K + 1)
    h = grid[1] - grid[0]
    base, _ = reference_state(profile, grid)
    base = base[:, :2]
    required = waypoint_accelerations(profile.waypoints, profile.durations)
    if required.size == 0 or required.max() <= NO_JUMP_MPS2:
        return ShapedReference(grid, base, accel_limit, 0.0, "feasible as planned")

    D = cp.Variable((K + 1, 2))  # deviation from the piecewise-linear path, m
    second = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(K - 1, K + 1)) / h**2
    first = sp.diags([-1.0, 1.0], [0, 1], shape=(K, K + 1)) / h
    W = _interpolation_matrix(grid, profile.arrival_times[1:])
    target = profile.waypoints[1:] - W @ base  # what D must add at each slot instant
    base_acc = second @ base
    base_vel = first @ base
    s = cp.Variable(nonneg=True)
    miss = W @ D - target
    constraints = [
        D[0] == 0, D[1] == 0,  # leave q[0] at v_1, as the run-up delivers it
        cp.norm(base_acc + second @ D, axis=1) <= accel_limit,
        cp.norm(base_vel + first @ D, axis=1) <= speed_limit,
        cp.norm(miss, axis=1) <= s,
    ]
    problem = cp.Problem(cp.Minimize(s + 0.1 * cp.sum_squares(miss) / len(target)), constraints)
    try:
        with warnings.catch_warnings():  # an inaccurate solution is judged on its limits below
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return ShapedReference(grid, base, accel_limit, _max_miss(grid, base, profile), "solver error")
    if D.value is None or problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        return ShapedReference(grid, base, accel_limit, _max_miss(grid, base, profile), str(problem.status))
    position = base + D.value
    if not within_limits(position, h, accel_limit, speed_limit):
        return ShapedReference(grid, base, accel_limit, _max_miss(grid, base, profile),
                               f"{problem.status}, limits not met")
    return ShapedReference(grid, position, accel_limit, _max_miss(grid, position, profile), "optimal")


def within_limits(position, h: float, accel_limit: float, speed_limit: float, rtol: float = LIMIT_RTOL) -> bool:
    """Whether a path sampled every ``h`` s (``position`` (K+1, 2), m) keeps its finite-difference
    acceleration within ``accel_limit`` (m/s²) and speed within ``speed_limit`` (m/s), up to ``rtol``."""
    speed = np.max(np.linalg.norm(np.diff(position, axis=0), axis=1)) / h
    return bool(peak_accel(position, h) <= accel_limit * (1 + rtol) and speed <= speed_limit * (1 + rtol))


def peak_accel(position, h: float) -> float:
    """The largest finite-difference acceleration of a path sampled every ``h`` s, m/s²."""
    return float(np.max(np.linalg.norm(np.diff(position, 2, axis=0), axis=1), initial=0.0) / h**2)


def _max_miss(grid, position, profile) -> float:
    W = _interpolation_matrix(grid, profile.arrival_times[1:])
    return float(np.max(np.linalg.norm(W @ position - profile.waypoints[1:], axis=1)))
