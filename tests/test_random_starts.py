"""The random-start benchmark's generator, and Prop's source-bow start, on the small scenario (N = 20)."""

import numpy as np
import pytest

from benchmarks import random_starts as rs
from planner import model
from planner.design import evaluate, violations
from planner.plan import solve_plan
from planner.solvers import initial, portfolio
from planner.solvers.ao import AOSettings


def _within_flight_limits(sc, waypoints, alpha) -> bool:
    speeds = model.segment_speeds(waypoints, alpha, sc.T, sc.N1, sc.N2)
    acc = model.transition_accelerations(waypoints, alpha, sc.T, sc.N1, sc.N2)
    return bool(np.all(speeds <= sc.V_max * (1 + 1e-6)) and np.all(acc <= sc.a_max * (1 + 1e-6)))


def test_random_starts_are_feasible_smooth_and_deterministic_per_seed(small_scenario):
    sc = small_scenario
    starts = rs.random_starts(sc, 6, seed=11)
    assert len(starts) == 6
    for start in starts:
        d = start.design
        assert violations(sc, d) == []
        assert 0 < d.alpha < 1
        assert _within_flight_limits(sc, d.waypoints, d.alpha), start.describe()
    again = rs.random_starts(sc, 6, seed=11)
    assert [s.draw for s in again] == [s.draw for s in starts]
    for a, b in zip(starts, again):
        np.testing.assert_array_equal(a.design.waypoints, b.design.waypoints)
        assert a.design.alpha == b.design.alpha and a.describe() == b.describe()
    other = rs.random_starts(sc, 6, seed=12)
    assert not np.allclose(other[0].design.waypoints, starts[0].design.waypoints)
    # the check can fail: the rounded target paths themselves break a_max at their α, and it is
    # the flyable projection that makes the starts smooth enough
    targets = [rs.shape_path(sc, s.shape) for s in starts]
    assert not all(_within_flight_limits(sc, t, s.design.alpha) for t, s in zip(targets, starts))


def test_too_few_draws_yield_fewer_starts_and_the_study_says_so(small_scenario):
    sc = small_scenario.replace(T=15.0)  # 700 m in 15 s at 50 m/s: almost only the straight line fits
    starts = rs.random_starts(sc, 4, seed=0, max_draws=4)
    assert len(starts) < 4
    assert all(violations(sc, s.design) == [] for s in starts)


def test_the_study_reports_the_best_of_its_runs_and_their_distribution(small_scenario):
    sc = small_scenario
    study = rs.run_random_starts(sc, k=3, seed=5)
    assert len(study.cse) == 3 and study.draws >= 3
    assert study.best == max(study.cse)
    assert evaluate(sc, study.best_design).cse == pytest.approx(study.best, rel=1e-12)
    q1, median, q3 = study.quartiles
    assert min(study.cse) <= q1 <= median <= q3 <= study.best
    starts = rs.random_starts(sc, 3, seed=5)
    # each run ends no lower than where it started (the AO accepts only improving steps)
    assert all(c >= evaluate(sc, s.design).cse for c, s in zip(study.cse, starts))
    assert study.best_start == starts[study.best_index].describe()


def test_prop_runs_the_source_bow_and_is_not_below_its_own_ao_result(small_scenario):
    sc = small_scenario
    phase1 = initial.source_bow(sc)
    assert phase1.shape == (sc.N1 + 1, 2)
    # bent toward S: phase 1 passes closer to q_S than the straight line does
    assert np.min(np.linalg.norm(phase1 - np.asarray(sc.q_S), axis=1)) < np.min(
        np.linalg.norm(initial.straight_line(sc, split=0.25)[:sc.N1 + 1] - np.asarray(sc.q_S), axis=1))
    start = portfolio.orbit_start(sc, phase1)
    assert start is not None and violations(sc, start) == []
    own = portfolio.advance(sc, portfolio.StartJob("source bow", start, graft=False), AOSettings()).result
    plan = solve_plan(sc, "prop")
    rows = {s["start"]: s for s in plan.starts}
    assert rows["source bow"]["cse"] == pytest.approx(own.cse, rel=1e-12)
    assert plan.evaluation().cse >= own.cse
    assert "orbit after source bow" not in rows  # it flies the orbit already: no graft


def test_the_quality_table_shows_the_random_column_and_flags_prop_below_it():
    from benchmarks.planner_quality import RANDOM_DESIGN, quality_markdown

    def row(value, prop, best):
        return {"axis": "T", "value": value, "a_max": 5.0, "prop": prop, "winner": "source bow", "wall_s": 1.0,
                "iterations": 100, "ben1": {"0.5": 100.0}, "prop_not_below_ben1": True,
                "random": {"best": best, "starts": 40, "seed": 0, "q1": 90.0, "median": 95.0, "q3": 99.0},
                "prop_minus_random_pct": 100 * (prop / best - 1), "prop_not_below_random": prop >= best * 0.999}

    results = {"workers": 1, "cpu_count": 2, "load_average_at_end": (1.0, 1.0, 1.0), "baseline_checkout": None,
               "rows": [row(70.0, 110.0, 110.05), row(100.0, 110.0, 110.5)]}
    text = quality_markdown(results)
    assert RANDOM_DESIGN in text
    assert "| 110.05 (40, 0) | 90.00 / 95.00 / 99.00 | -0.05 % |" in text
    assert "| 110.50 (40, 0) | 90.00 / 95.00 / 99.00 | -0.45 % **below** |" in text
    assert "more than 0.1 % below the best random start at 1 of 2" in text
