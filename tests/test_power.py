"""The power sub-problem: closed form optimality and the paper's SCA reaching it (docs/model.md §8.5)."""

import numpy as np
import pytest

from planner.design import FLIGHT_LIMITS, Design, evaluate, slot_gains, violations
from planner.solvers import initial
from planner.solvers.power import closed_form_powers, sca_powers


def wiggled(scenario, rng, amplitude=40.0):
    w = initial.straight_line(scenario)
    w[1:-1] += rng.uniform(-amplitude, amplitude, size=w[1:-1].shape)
    return w


def test_closed_form_is_feasible_and_beats_random_feasible_powers(small_scenario):
    sc = small_scenario
    rng = np.random.default_rng(3)
    for _ in range(10):
        w = wiggled(sc, rng)
        P_S, P_R = closed_form_powers(sc, w)
        alpha = 0.5
        best = Design(alpha, w, P_S, P_R)
        # a random wiggle may be too fast or too sharp to fly; powers must still be feasible
        assert not [v for v in violations(sc, best) if v.requirement not in FLIGHT_LIMITS]
        top = evaluate(sc, best).rate_avg
        for _ in range(20):
            trial = best.with_(P_S=P_S * rng.uniform(0, 1, P_S.shape),
                               P_R=sc.P_R_max * rng.uniform(0, 1, P_R.shape))
            assert evaluate(sc, trial).rate_avg <= top * (1 + 1e-12)


def test_relay_stays_silent_where_the_eavesdropper_hears_better(small_scenario):
    sc = small_scenario
    w = initial.straight_line(sc)
    w[sc.N1 + 1:-1] = sc.q_E  # phase-2 slots right above q̂_E
    _, P_R = closed_form_powers(sc, w)
    g = slot_gains(sc, w)
    assert np.all(P_R[g.RD <= g.RE_robust] == 0)
    assert np.all(P_R[g.RD > g.RE_robust] == sc.P_R_max)
    assert (P_R == 0).any()


@pytest.mark.parametrize("seed", [0, 1])
def test_sca_reaches_the_closed_form(small_scenario, seed):
    sc = small_scenario
    rng = np.random.default_rng(seed)
    w = wiggled(sc, rng, 30.0)
    # put some phase-2 slots over q̂_E so the SCA must also turn the relay down
    w[sc.N1 + 2:sc.N1 + 4] = sc.q_E
    P_S, P_R = closed_form_powers(sc, w)
    start = Design(0.4, w, P_S * rng.uniform(0, 1, P_S.shape), sc.P_R_max * rng.uniform(0, 1, P_R.shape))
    closed = evaluate(sc, start.with_(P_S=P_S, P_R=P_R))
    res = sca_powers(sc, start)
    assert set(res.statuses) == {"optimal"}
    # P_S reaches the closed form (its rate is steep in P_S)
    assert res.P_S == pytest.approx(P_S, rel=1e-5, abs=1e-9)
    # the value reaches the closed form's
    reached = evaluate(sc, start.with_(P_S=res.P_S, P_R=res.P_R))
    assert reached.rate_avg == pytest.approx(closed.rate_avg, rel=1e-3)
    assert reached.rate_avg > evaluate(sc, start).rate_avg
    # At these SNRs R2^sec is flat in P_R (log(snr_D/snr_E) once P_R >> 1/snr), so each SCA
    # step moves P_R by only about 1/snr_E - 1/snr_D W: the paper's SCA reaches the closed
    # form in value, not the P_R vertex itself within a practical number of steps.
    # started at the closed form, the SCA keeps its P_S and its value
    again = sca_powers(sc, start.with_(P_S=P_S, P_R=P_R))
    assert again.P_S == pytest.approx(P_S, rel=1e-5)
    kept = evaluate(sc, start.with_(P_S=again.P_S, P_R=again.P_R))
    assert kept.rate_avg == pytest.approx(closed.rate_avg, rel=1e-6)


def test_a_failing_sca_solve_keeps_the_powers_it_has_and_says_so(small_scenario, monkeypatch):
    """Clarabel can raise on a sub-problem (InsufficientProgress): the SCA stops with the powers
    of its last solved step, records why, and the AO goes on (no traceback from the CLI)."""
    import cvxpy as cp

    sc = small_scenario
    w = wiggled(sc, np.random.default_rng(0), 30.0)
    P_S, P_R = closed_form_powers(sc, w)
    start = Design(0.4, w, 0.5 * P_S, P_R)
    solved = sca_powers(sc, start, max_iterations=1)
    assert solved.statuses == ("optimal",) and not np.array_equal(solved.P_S, start.P_S)

    def fail(*args, **kwargs):
        raise cp.error.SolverError("Solver 'CLARABEL' failed.")

    monkeypatch.setattr(cp.Problem, "solve", fail)
    failed = sca_powers(sc, start)
    assert failed.statuses == ("solver_error (CLARABEL)",)
    assert np.array_equal(failed.P_S, start.P_S) and np.array_equal(failed.P_R, start.P_R)
