"""Certifiable plans and the outage-constrained design against the instantaneous warden.

Scenario keys and their bad values, the outage cap against its closed form and a counting Monte
Carlo, the plan file recording claim and design (and still reading 1.0), --certify choosing a
margin that makes the check decide PASS, and the outage requirement's negative controls.
Small scenarios (N1 = N2 = 10) and small trial budgets keep this fast.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from montecarlo_fixtures import with_design
from planner import model
from planner.certify import (certification_margin, parse_certify, predicted_dep_lower,
                             predicted_outage_upper)
from planner.cli import main as planner_main
from planner.plan import PlanError, load_plan, plan_from_dict, plan_to_dict
from planner.scenario import ScenarioError, build_scenario, scenario_from_mapping
from planner.plan import solve_plan
from linksim.montecarlo import check_plan, make_settings
from linksim.montecarlo.covertness import outage_method
from linksim.montecarlo.check_settings import SettingsError
from foundation.stats import clopper_pearson
from linksim.montecarlo.wardens import block_detection_error, instantaneous_outage

SMALL = ("N1=10", "N2=10")
OUTAGE = ("covert_criterion=outage", "outage_max=0.05")


def _check(doc, check_id):
    return next(c for c in doc["checks"] if c["id"] == check_id)


def _verify(doc, trials=100_000, **kw):
    return check_plan(doc, make_settings(trials=trials, seed=3, **kw))


def _worst_slot(check_doc) -> int:
    """Index of the slot whose searched worst warden position has the largest λ (largest outage)."""
    return int(np.argmax([s["lambda"] for s in check_doc["worst_case"]["warden"]["slots"]]))


@pytest.fixture(scope="module")
def mean_plan_doc():
    return plan_to_dict(solve_plan(build_scenario(overrides=SMALL), "ben2"))


@pytest.fixture(scope="module")
def outage_plan_doc():
    return plan_to_dict(solve_plan(build_scenario(overrides=SMALL + OUTAGE + ("covert_margin=0.05",)), "ben2"))


# ---------------------------------------------------------------------------- scenario keys
@pytest.mark.parametrize("values, needle", [
    ({"covert_margin": 1}, "key 'covert_margin': must lie in [0, 1), got 1"),
    ({"covert_margin": -0.1}, "key 'covert_margin'"),
    ({"covert_criterion": "outage", "outage_max": 0}, "key 'outage_max': must lie in (0, 1), got 0"),
    ({"covert_criterion": "outage", "outage_max": 1.0}, "key 'outage_max'"),
    ({"covert_criterion": "outage"}, "outage_max: required with covert_criterion = 'outage'"),
    ({"outage_max": 0.05}, "outage_max: only used with covert_criterion = 'outage'"),
    ({"covert_criterion": "peak"}, "key 'covert_criterion'"),
])
def test_bad_covertness_keys_are_rejected_in_one_line_naming_the_key(values, needle):
    with pytest.raises(ScenarioError) as err:
        scenario_from_mapping(values)
    assert needle in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("argv, needle", [
    (["--certify", "0"], "--certify: trials must lie in 1..1,000,000,000,000, got 0"),
    (["--certify", "1000,1.5"], "--certify: confidence must lie in (0, 1)"),
    (["--certify", "many"], "--certify: trials must be an integer"),
    (["--certify", "1000", "--set", "covert_margin=0.1"], "--certify: chooses covert_margin itself"),
    (["--set", "covert_margin=1"], "key 'covert_margin'"),
    (["--set", "covert_criterion=outage", "--set", "outage_max=0"], "key 'outage_max'"),
])
def test_bad_certify_and_keys_on_the_command_line_exit_2_with_one_line(argv, needle, tmp_path, capsys):
    out = tmp_path / "p.json"
    assert planner_main(["solve", "--scheme", "ben2", *SMALL_SET, *argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert needle in err and len(err.splitlines()) == 1
    assert not out.exists()


SMALL_SET = ("--set", "N1=10", "--set", "N2=10")


# ---------------------------------------------------------------------------- the covertness law
def test_design_ratio_of_each_criterion():
    assert model.design_covert_ratio(0.01) == pytest.approx(0.01)
    assert model.design_covert_ratio(0.01, 0.2) == pytest.approx(0.008)
    assert model.design_covert_ratio(0.01, 0.0, "outage", 0.05) == pytest.approx(0.01 / np.log(20.0))
    assert model.design_covert_ratio(0.01, 0.5, "outage", np.exp(-2)) == pytest.approx(0.0025)
    # the mean constraint the plan claims still holds where the outage cap is looser (δ > 1/e)
    assert model.design_covert_ratio(0.01, 0.1, "outage", 0.5) == pytest.approx(0.009)
    sc = build_scenario(overrides=OUTAGE + ("covert_margin=0.1",))
    assert model.scenario_covert_ratio(sc) == pytest.approx(0.009 / np.log(20.0))


@pytest.mark.parametrize("delta", [0.5, 0.2, 0.05, 0.01])
def test_outage_cap_meets_the_closed_form_exactly(delta):
    eps = 0.01
    lam = float(model.design_covert_ratio(eps, 0.0, "outage", delta))
    # at the cap the outage is δ; for δ > 1/e the mean constraint λ <= ε binds: e^{-1} < δ
    assert float(instantaneous_outage(lam, eps)) == pytest.approx(min(delta, np.exp(-1.0)), rel=1e-12)
    if delta < np.exp(-1.0):  # the closed form rises with λ: 20% more source power breaks the cap
        assert float(instantaneous_outage(1.2 * lam, eps)) > delta


@pytest.mark.parametrize("delta", [0.2, 0.05])
def test_outage_cap_against_a_counting_monte_carlo(delta):
    """Count blocks with DEP_block = max(0, 1 - λX) < 1 - ε, X ~ Exp(1): the exact interval holds
    δ at the cap and excludes it at 1.2 x the cap (negative control)."""
    eps, n = 0.01, 400_000
    rng = np.random.default_rng(11)
    X = rng.standard_exponential(n)
    lam = float(model.design_covert_ratio(eps, 0.0, "outage", delta))
    for factor, inside in ((1.0, True), (1.2, False)):
        a = 1.0  # P̂ |h_RW|² = 1: the block's source power is λ X
        k = int(np.count_nonzero(block_detection_error(factor * lam * X, a, 1.0) < 1.0 - eps))
        lo, hi = clopper_pearson(k, n, 1e-3)
        assert bool(lo <= delta <= hi) is inside


# ---------------------------------------------------------------------------- designs and plan file
@pytest.mark.parametrize("scheme", ["ben2", "ben1"])
def test_every_scheme_designs_against_the_ratio(scheme):
    base = build_scenario(overrides=SMALL)
    for sc in (base.replace(covert_margin=0.2),
               base.replace(covert_criterion="outage", outage_max=0.01)):
        plan = solve_plan(sc, scheme)
        assert not plan.violations()
        ev = plan.evaluation()
        ratio = 1.0 - ev.dep_lower  # robust λ per slot
        assert np.all(ratio <= model.scenario_covert_ratio(sc) * (1 + 1e-9))
        assert np.max(ratio) == pytest.approx(model.scenario_covert_ratio(sc), rel=1e-6)  # the cap binds somewhere
        assert model.scenario_covert_ratio(sc) < sc.eps


def test_plan_records_claim_and_design_and_reads_version_1_0(outage_plan_doc, tmp_path):
    doc = outage_plan_doc
    assert doc["version"] == "1.2"
    cov = doc["covertness"]
    assert cov["claim"] == {"eps": 0.01, "criterion": "outage", "outage_max": 0.05}
    assert cov["design"]["covert_margin"] == 0.05
    assert cov["design"]["ratio_max"] == pytest.approx(0.0095 / np.log(20.0))
    assert cov["certify"] is None
    old = copy.deepcopy(doc)
    old["version"] = "1.0"
    del old["covertness"]
    for key in ("covert_margin", "covert_criterion", "outage_max"):
        del old["scenario"][key]
    plan = plan_from_dict(old, allow_edited=True)  # a 1.0 file carries no hash
    assert (plan.scenario.covert_margin, plan.scenario.covert_criterion) == (0.0, "mean")
    bad = copy.deepcopy(doc)
    bad["version"] = "0.9"
    with pytest.raises(PlanError, match="plan version '0.9' is not supported"):
        plan_from_dict(bad)


# ---------------------------------------------------------------------------- --certify
def test_certification_margin_is_the_smallest_that_decides():
    sc = build_scenario(overrides=SMALL)
    n, conf = 200_000, 0.99
    m, record = certification_margin(sc, n, conf)
    alpha = (1 - conf) / sc.N1
    bound = 1 - sc.eps
    assert float(predicted_dep_lower(1 - sc.eps * (1 - m), n, alpha)) >= bound - 1e-12
    assert float(predicted_dep_lower(1 - sc.eps * (1 - 0.95 * m), n, alpha)) < bound
    assert record["trials"] == n and record["confidence"] == conf and record["safety_sigmas"] == 3.0
    # more trials, a smaller margin; the outage criterion has its own
    assert certification_margin(sc, 4 * n, conf)[0] < m
    so = build_scenario(overrides=SMALL + OUTAGE)
    mo, _ = certification_margin(so, n, conf)
    delta = so.outage_max
    assert float(predicted_outage_upper(delta ** (1 / (1 - mo)), n, alpha)) <= delta + 1e-12
    assert float(predicted_outage_upper(delta ** (1 / (1 - 0.95 * mo)), n, alpha)) > delta
    assert parse_certify("5000") == (5000, 0.99)


def test_certify_picks_a_margin_that_decides_pass(tmp_path, capsys):
    n = 200_000
    plain, certified = tmp_path / "plain.json", tmp_path / "cert.json"
    assert planner_main(["solve", "--scheme", "ben2", *SMALL_SET, "-o", str(plain)]) == 0
    assert planner_main(["solve", "--scheme", "ben2", *SMALL_SET, "--certify", f"{n},0.99",
                         "-o", str(certified)]) == 0
    assert "certified for 200,000 trials" in capsys.readouterr().out
    plan = load_plan(certified)
    assert plan.certification["trials"] == n and plan.scenario.covert_margin > 0
    assert plan.scenario.eps == 0.01  # the claim is unchanged
    settings = dict(trials=n, confidence=0.99)
    cov = _check(_verify(plan_to_dict(plan), **settings), "covertness.paper")
    assert cov["verdict"] == "PASS"
    # negative control: at its bound the uncertified plan cannot be decided
    assert _check(_verify(plan_to_dict(load_plan(plain)), **settings), "covertness.paper")["verdict"] == "INCONCLUSIVE"


def test_certified_plan_is_decided_by_the_check_it_was_certified_for(tmp_path, capsys):
    """solve --certify N,C then check --trials N --confidence C: PASS with nothing INCONCLUSIVE.
    The planner's robust bound is nearly exact, so some dep_claim intervals straddle dep_lower;
    there the exact worst case decides, the simulation agreeing with it."""
    import json

    from linksim.cli import main as linksim_main

    plan, out = tmp_path / "cert.json", tmp_path / "check.json"
    assert planner_main(["solve", *SMALL_SET, "--certify", "200000,0.99", "-o", str(plan)]) == 0
    assert linksim_main(["check", str(plan), "--trials", "200000", "--confidence", "0.99", "-q",
                         "-o", str(out)]) == 0
    capsys.readouterr()
    doc = json.loads(out.read_text())
    assert doc["overall"] == "PASS" and all(c["verdict"] == "PASS" for c in doc["checks"])
    d = _check(doc, "dep_claim")
    by_search = [s for s in d["slots"] if s["decided_by"] == "worst-case search"]
    assert by_search and all(s["lower"] < s["bound"] <= s["upper"] for s in by_search)
    assert all(s["bound"] <= s["dep_star"] <= s["upper"] for s in by_search)


# ---------------------------------------------------------------------------- outage requirement
def test_outage_requirement_passes_the_outage_plan_and_fails_the_mean_plan(mean_plan_doc, outage_plan_doc):
    out = _verify(outage_plan_doc, wardens=("instantaneous",))
    c = _check(out, "covert_outage.instantaneous")
    assert c["verdict"] == "PASS" and c["method"] == "counting"
    assert out["plan"]["outage_max"] == 0.05
    for s in c["slots"]:
        assert s["upper"] <= 0.05 and s["lower"] <= s["closed_form"] <= s["upper"] + 1e-3
    # the plan claims no outage: no requirement unless asked for, then it fails
    plain = _verify(mean_plan_doc, wardens=("instantaneous",))
    assert not any(c["requirement"] == "covert_outage" for c in plain["checks"])
    asked = _verify(mean_plan_doc, wardens=("instantaneous",), outage_max=0.05)
    c = _check(asked, "covert_outage.instantaneous")
    assert c["verdict"] == "FAIL" and asked["overall"] == "FAIL" and c["margin"] < 0


def test_outage_plan_with_source_power_raised_20_percent_in_one_slot_fails(outage_plan_doc):
    plan = plan_from_dict(outage_plan_doc)
    k = _worst_slot(_verify(outage_plan_doc, trials=65_536))
    P_S = plan.design.P_S.copy()
    P_S[k] *= 1.2
    out = _verify(with_design(outage_plan_doc, P_S=P_S), wardens=("paper",))  # instantaneous added
    c = _check(out, "covert_outage.instantaneous")
    assert c["verdict"] == "FAIL" and c["worst_slot"] == k + 1
    assert [s["slot"] for s in c["slots"] if s["verdict"] == "FAIL"] == [k + 1]


def test_small_outage_is_decided_by_importance_sampling():
    doc = plan_to_dict(solve_plan(build_scenario(overrides=SMALL + (
        "covert_criterion=outage", "outage_max=1e-6", "covert_margin=0.1")), "ben2"))
    settings = make_settings(trials=20_000)
    assert outage_method(settings, 20_000, 1e-6) == "importance_sampling"
    out = _verify(doc, trials=20_000, wardens=("instantaneous",))
    c = _check(out, "covert_outage.instantaneous")
    assert c["method"] == "importance_sampling" and c["verdict"] == "PASS"
    for s in c["slots"]:
        assert s["lower"] <= s["closed_form"] <= s["upper"] <= 1e-6
    # negative control: 50% more source power in the worst slot (its searched worst position
    # has some slack below the robust bound, which 20% would not always use up)
    plan = plan_from_dict(doc)
    k = _worst_slot(out)
    P_S = plan.design.P_S.copy()
    P_S[k] *= 1.5
    j = (k + 1) % len(P_S)
    P_S[j] = 0.0  # and a silent slot: no outage is possible there
    bad = _check(_verify(with_design(doc, P_S=P_S), trials=20_000, wardens=("instantaneous",)),
                 "covert_outage.instantaneous")
    assert bad["verdict"] == "FAIL" and bad["worst_slot"] == k + 1
    assert bad["slots"][j]["verdict"] == "PASS" and bad["slots"][j]["upper"] == 0.0


def test_bad_outage_max_setting_is_one_line():
    with pytest.raises(SettingsError, match="setting 'outage_max': must lie in \\(0, 1\\), got 0"):
        make_settings(outage_max=0.0)
