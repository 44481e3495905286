"""Planner-side re-checks of a run and the adapters to the linksim steps (with negative controls)."""

from __future__ import annotations

import copy

import pytest

from planner.plan import plan_from_dict, plan_to_dict
from planner.scenario import DEFAULT
from planner.plan import solve_plan
from verify.runs import steps
from verify.plan_rechecks import plan_checks
from verify.report_rows import parse_row_key, row_key, row_label, run_verdicts, worst


@pytest.fixture(scope="module")
def plan_doc():
    return plan_to_dict(solve_plan(DEFAULT.replace(N1=6, N2=6), "ben2"))


def _by_req(doc):
    return {c["requirement"]: c for c in plan_checks(plan_from_dict(doc, allow_edited=True), doc)}


def test_feasible_plan_passes_every_planner_check(plan_doc):
    checks = _by_req(plan_doc)
    assert set(checks) == {"speed", "acceleration", "endpoint", "covertness", "power", "energy", "plan_integrity"}
    assert all(c["verdict"] == "PASS" for c in checks.values()), checks
    assert checks["speed"]["margin"] > 0 and checks["speed"]["unit"] == "m/s"
    assert checks["covertness"]["warden"] == "robust bound (P2b)"
    assert checks["covertness"]["margin"] >= -1e-12


def test_speed_violation_fails_with_its_segment(plan_doc):
    doc = copy.deepcopy(plan_doc)
    doc["waypoints"][3][1] += 400.0  # segments 3 and 4 now far too fast
    checks = _by_req(doc)
    assert checks["speed"]["verdict"] == "FAIL" and checks["speed"]["margin"] < 0
    assert checks["speed"]["worst_slot"] in (3, 4)
    assert checks["plan_integrity"]["verdict"] == "FAIL"  # the stored claims no longer match the design
    assert checks["endpoint"]["verdict"] == "PASS"


def test_covert_power_and_endpoint_violations(plan_doc):
    doc = copy.deepcopy(plan_doc)
    doc["P_S"][1] *= 3.0
    checks = _by_req(doc)
    assert checks["covertness"]["verdict"] == "FAIL" and checks["covertness"]["worst_slot"] == 2
    assert checks["covertness"]["margin"] < 0
    doc = copy.deepcopy(plan_doc)
    doc["P_R"][-1] = 2.0 * doc["scenario"]["P_R_max"]
    assert _by_req(doc)["power"]["verdict"] == "FAIL"
    doc = copy.deepcopy(plan_doc)
    doc["waypoints"][0] = [1.0, 350.0]
    checks = _by_req(doc)
    assert checks["endpoint"]["verdict"] == "FAIL" and checks["endpoint"]["margin"] < 0


def test_an_acceleration_violation_fails_its_own_check_not_the_integrity(plan_doc):
    doc = copy.deepcopy(plan_doc)
    doc["scenario"]["a_max"] = 0.01  # the straight plan's turns now break the limit
    checks = _by_req(doc)
    assert checks["acceleration"]["verdict"] == "FAIL" and checks["acceleration"]["margin"] < 0
    assert checks["acceleration"]["unit"] == "m/s²"
    assert all("acceleration" not in line for line in checks["plan_integrity"]["message"].split("; "))
    doc["scenario"]["a_max"] = None
    assert "acceleration" not in _by_req(doc)  # no limit, no check


def test_verdict_rows_and_worst():
    assert worst(["PASS", "INCONCLUSIVE", "PASS"]) == "INCONCLUSIVE"
    assert worst(["PASS", "FAIL", "INCONCLUSIVE"]) == "FAIL"
    assert worst([]) is None
    key = row_key("montecarlo", {"requirement": "covertness", "warden": "instantaneous"})
    assert parse_row_key(key) == ("montecarlo", "covertness", "instantaneous")
    assert "warden instantaneous" in row_label(key) and "Monte Carlo" in row_label(key)
    record = {"planner_checks": {"checks": [{"requirement": "speed", "verdict": "PASS"}]},
              "montecarlo": {"checks": [{"requirement": "covertness", "warden": "paper", "verdict": "PASS"},
                                        {"requirement": "covertness", "warden": "paper", "verdict": "FAIL"}]}}
    assert run_verdicts(record) == {"montecarlo:covertness[paper]": "FAIL", "planner:speed": "PASS"}


def test_result_documents_are_checked_against_the_contract():
    good = {"checks": [{"id": "a", "requirement": "speed", "verdict": "PASS", "worst_slot": None,
                        "margin": 1.0, "message": "ok"}], "overall": "PASS"}
    assert steps.result_problem(good) is None
    assert "no 'checks' list" in steps.result_problem({"overall": "PASS"})
    bad = copy.deepcopy(good)
    bad["checks"][0]["verdict"] = "OK"
    assert "verdict 'OK'" in steps.result_problem(bad)
    bad = copy.deepcopy(good)
    del bad["checks"][0]["margin"]
    assert "lacks margin" in steps.result_problem(bad)
    assert "'overall'" in steps.result_problem({"checks": [], "overall": "MAYBE"})
    assert "JSON object" in steps.result_problem([1])


def test_step_settings_are_linksims_own_classes_and_bad_ones_give_one_line():
    assert steps.montecarlo_settings({"trials": 100}, seed=7).seed == 7
    assert steps.flight_settings({"origin": [47.0, 8.0, 400.0]}, seed=3).origin.lat_deg == 47.0
    assert steps.flight_settings({"tolerances": {"position_m": 9.0}}).tolerances.position_m == 9.0
    with pytest.raises(ValueError, match="^origin: latitude 95"):
        steps.flight_settings({"origin": [95.0, 8.0]})
    with pytest.raises(ValueError) as err:
        steps.montecarlo_settings({"trials": "many"})
    assert str(err.value) == "trials: Input should be a valid integer, unable to parse string as an integer"
    with pytest.raises(ValueError, match="^\\[flight\\] settings: speedup must be a finite number > 0"):
        steps.run_step("flight", {}, {"speedup": 0}, seed=1)
