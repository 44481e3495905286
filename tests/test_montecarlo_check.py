"""check_plan end to end: the verifier fails where it must, and never falsely at the bound."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from scipy import integrate

from montecarlo_fixtures import small_mean_plan_doc, small_plan_doc  # noqa: F401  (session fixtures)
from montecarlo_fixtures import r2_claims_without_triangle_correction, with_claims, with_design

from planner import model
from planner.plan import plan_from_dict, plan_hash
from linksim.montecarlo import check_document_errors, check_plan, make_settings
from linksim.montecarlo.dep_claim import dep_claim_verdicts
from linksim.montecarlo.worst_case import search_eavesdropper, search_warden
from linksim.montecarlo.physics import Radio, relay_ground_gain, relay_positions, secrecy_rate


def _check(doc, check_id):
    return next(c for c in doc["checks"] if c["id"] == check_id)


def _run(doc, trials=100_000, seed=1, **kw):
    return check_plan(doc, make_settings(trials=trials, seed=seed, **kw))


@pytest.fixture(scope="module")
def honest_check(small_plan_doc):
    return _run(small_plan_doc, trials=200_000)


# ---------------------------------------------------------------------------- covertness
def test_source_power_above_the_covert_cap_fails_covertness_at_that_slot(small_plan_doc, honest_check):
    plan = plan_from_dict(small_plan_doc)
    cap = np.asarray(small_plan_doc["metrics"]["claims"]["covert_cap"])
    k = 6  # slot 7
    P_S = plan.design.P_S.copy()
    P_S[k] = 2.0 * cap[k]
    doc = with_design(small_plan_doc, P_S=P_S)
    assert plan_from_dict(doc).violations()  # the planner agrees the plan breaks P2b
    out = _run(doc, wardens=("paper", "instantaneous"))
    for cid in ("covertness.paper", "covertness.instantaneous"):
        c = _check(out, cid)
        assert c["verdict"] == "FAIL" and c["worst_slot"] == k + 1 and c["margin"] < 0
        assert f"slot {k + 1}" in c["message"]
        bad = [s["slot"] for s in c["slots"] if s["verdict"] == "FAIL"]
        assert bad == [k + 1]
        assert c["slots"][k]["upper"] < 1 - plan.scenario.eps
    assert out["worst_case"]["warden"]["covert_violations"] == [k + 1]
    witness = out["worst_case"]["warden"]["slots"][k]
    assert witness["dep_star"] < 1 - plan.scenario.eps  # the searched position proves it
    assert out["overall"] == "FAIL"
    # negative control: the plan as solved does not fail
    assert _check(honest_check, "covertness.paper")["verdict"] != "FAIL"


def test_robust_cap_is_conservative_so_a_small_excess_is_not_a_violation(small_plan_doc, honest_check):
    """P_S 5% above the robust cap breaks P2b, but the true worst position still satisfies
    DEP >= 1 - ε: the verifier measures, it does not restate the planner's bound."""
    slots = honest_check["worst_case"]["warden"]["slots"]
    k = max(range(len(slots)), key=lambda i: slots[i]["exact_cap"] / slots[i]["P_S"])
    assert slots[k]["exact_cap"] / slots[k]["P_S"] > 1.12
    plan = plan_from_dict(small_plan_doc)
    P_S = plan.design.P_S.copy()
    P_S[k] *= 1.05
    out = _run(with_design(small_plan_doc, P_S=P_S), trials=400_000)
    slot = _check(out, "covertness.paper")["slots"][k]
    assert slot["verdict"] == "PASS" and slot["lower"] > 1 - plan.scenario.eps
    assert out["worst_case"]["warden"]["covert_violations"] == []


def _ergodic_rate_at_peak_jamming(radio, P_S, gain_SR):
    """E over |h_RR|² ~ Exp(ψ) of B log2(1 + P_S g / (P̂ |h_RR|² + σ²)), by quadrature."""
    def f(y):
        return np.exp(-y) * radio.B * np.log2(1 + P_S * gain_SR / (radio.P_J_max * radio.psi * y + radio.sigma2))
    return integrate.quad(f, 0, np.inf, epsabs=1e-6, epsrel=1e-13, limit=200)[0]


@pytest.fixture(scope="module")
def exact_bound_doc(small_plan_doc):
    """A plan at the exact bounds: P_S at the true worst-case covert limit in every slot, R1 and
    R̄ claims equal to the exact ergodic rates, R2 claims tight (the triangle bound is exact)."""
    plan = plan_from_dict(small_plan_doc)
    radio = Radio.of(plan)
    q1, q2 = relay_positions(plan)
    worst = search_warden(radio, q1, plan.design.P_S, make_settings())
    P_S = radio.eps * radio.P_J_max * worst.gain_RW / worst.mean_gain_SW
    doc = with_design(small_plan_doc, P_S=P_S)
    g_SR = relay_ground_gain(radio, q1, np.asarray(radio.q_S))
    R1 = np.array([_ergodic_rate_at_peak_jamming(radio, P_S[s], g_SR[s]) for s in range(len(P_S))])
    e = search_eavesdropper(radio, q2, plan.design.P_R, plan.design.alpha, make_settings())
    rate_avg = min(plan.design.alpha * R1.mean(), e.average)
    dep_exact = model.detection_error_probability(P_S, worst.mean_gain_SW, worst.gain_RW, radio.P_J_max)
    return with_claims(doc, R1_sec=R1, rate_avg=rate_avg, dep_lower=dep_exact)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_plan_at_the_exact_bound_is_never_a_false_fail(exact_bound_doc, seed):
    out = _run(exact_bound_doc, trials=100_000, seed=seed)
    eps = exact_bound_doc["scenario"]["eps"]
    assert all(abs(s["dep_star"] - (1 - eps)) < 1e-12 for s in out["worst_case"]["warden"]["slots"])
    for c in out["checks"]:
        assert c["verdict"] in ("PASS", "INCONCLUSIVE"), (c["id"], c["message"])
    # it is genuinely at the bound: the intervals straddle it
    assert _check(out, "covertness.paper")["verdict"] == "INCONCLUSIVE"
    assert _check(out, "rate_R1")["verdict"] == "INCONCLUSIVE"
    # dep_lower = DEP* exactly: where the interval straddles it, the exact worst case decides
    d = _check(out, "dep_claim")
    straddling = [s for s in d["slots"] if s["lower"] < s["bound"] <= s["upper"]]
    assert straddling and d["verdict"] == "PASS", d["message"]
    assert all(s["decided_by"] == "worst-case search" and s["verdict"] == "PASS" for s in straddling)
    assert not any(s["verdict"] == "INCONCLUSIVE" for s in d["slots"])
    assert f"{len(straddling)} slot(s) decided by the exact worst case (simulation interval contains DEP*)" \
        in d["message"]


# ---------------------------------------------------------------------------- rates
def test_R2_claim_without_the_triangle_correction_fails(small_plan_doc, honest_check):
    claims = r2_claims_without_triangle_correction(small_plan_doc)
    doc = with_claims(small_plan_doc, R2_sec=claims)
    out = _run(doc, trials=20_000)
    c = _check(out, "rate_R2")
    assert c["verdict"] == "FAIL" and c["margin"] < 0 and out["overall"] == "FAIL"
    plan = plan_from_dict(doc)
    radio = Radio.of(plan)
    _, q2 = relay_positions(plan)
    for slot in c["slots"]:
        s = slot["slot"] - plan.scenario.N1 - 1
        if plan.design.P_R[s] == 0:
            continue
        assert slot["verdict"] == "FAIL" and slot["violations"] > 0
        # the witness proves it: recompute the secrecy rate at the drawn position
        w = np.asarray(slot["min_drawn_position"])
        assert np.hypot(*(w - np.asarray(radio.q_E))) <= radio.r_E
        assert float(secrecy_rate(radio, plan.design.P_R[s], q2[s], w)) < slot["claim"]
    # negative control: the planner's claims (with the correction) hold at every draw
    assert _check(honest_check, "rate_R2")["verdict"] == "PASS"
    assert all(s["violations"] == 0 for s in _check(honest_check, "rate_R2")["slots"])


def test_R1_semantics_peak_versus_mean(small_plan_doc, small_mean_plan_doc):
    """jam_in_rate = peak claims the rate for every jamming draw, mean only on average."""
    mean_out = _run(small_mean_plan_doc, trials=200_000)
    c = _check(mean_out, "rate_R1")
    assert c["verdict"] == "PASS", c["message"]
    assert all(s["worst"]["upper"] < s["bound"] for s in c["slots"])  # would fail per draw
    # a peak plan whose claims were computed with P̂/2 must fail
    plan = plan_from_dict(small_plan_doc)
    sc = plan.scenario
    q1, _ = relay_positions(plan)
    g = model.air_to_ground_gain(q1, sc.q_S, sc.H, sc.beta0)
    optimistic = model.phase1_rate_lower_bound(plan.design.P_S, g, sc.P_J_max / 2, sc.psi, sc.sigma2, sc.B)
    out = _run(with_claims(small_plan_doc, R1_sec=optimistic), trials=50_000)
    assert _check(out, "rate_R1")["verdict"] == "FAIL"


def test_tampered_claims_fail(small_plan_doc, honest_check):
    claims = small_plan_doc["metrics"]["claims"]
    dep = np.asarray(claims["dep_lower"])
    dep[3] = 0.999
    r1 = np.asarray(claims["R1_sec"]) * 1.01
    doc = with_claims(small_plan_doc, dep_lower=dep, R1_sec=r1,
                      rate_avg=small_plan_doc["metrics"]["rate_avg"] * 1.05)
    out = _run(doc, trials=50_000)
    d = _check(out, "dep_claim")
    assert d["verdict"] == "FAIL" and d["worst_slot"] == 4
    assert d["slots"][3]["upper"] < 0.999 and d["slots"][3]["decided_by"] == "simulation"
    assert "proves the claim wrong at slot(s) [4]" in d["message"]
    assert _check(out, "rate_R1")["verdict"] == "FAIL"
    assert _check(out, "rate_avg")["verdict"] == "FAIL"
    for cid in ("dep_claim", "rate_R1", "rate_avg"):
        assert _check(honest_check, cid)["verdict"] != "FAIL"


# ---------------------------------------------------------------------------- the DEP claim's decision
def test_dep_claim_decision_rule_covers_every_branch():
    b = 0.99
    lo = np.array([0.991, 0.980, 0.989, 0.989, 0.989, 0.989, 0.989, 0.5])
    hi = np.array([0.992, 0.985, 0.991, 0.991, 0.991, 0.991, 0.991, 1.0])
    dep_star = np.array([0.9915,   # interval above b: the simulation decides PASS
                         0.9915,   # interval below b: the simulation decides FAIL, whatever DEP* says
                         0.99 - 1e-6,  # straddles, DEP* < b: the search proves the claim wrong
                         0.99 + 1e-6,  # straddles, DEP* inside the interval: the exact worst case decides
                         0.991,    # DEP* at the interval's upper end still agrees
                         0.99 - 5e-13,  # DEP* = b within the float tolerance of the search
                         0.9911,   # interval below DEP*: the simulation contradicts the model
                         0.9905])  # interval [0.5, 1] contains DEP* but corroborates nothing
    verdicts, by = dep_claim_verdicts(lo, hi, b, dep_star)
    assert list(verdicts) == ["PASS", "FAIL", "FAIL", "PASS", "PASS", "PASS", "INCONCLUSIVE", "INCONCLUSIVE"]
    assert list(by) == ["simulation", "simulation", "worst-case search", "worst-case search",
                        "worst-case search", "worst-case search", "undecided", "undecided"]


def test_dep_lower_raised_above_dep_star_inside_the_interval_fails_by_the_search(small_plan_doc, honest_check):
    """A claim the simulation cannot tell from the truth at this budget, but the exact worst case
    shows is 1e-5 too high, fails; the untouched slots still pass."""
    k = 9
    dep = np.asarray(small_plan_doc["metrics"]["claims"]["dep_lower"])
    dep_star = honest_check["worst_case"]["warden"]["slots"][k]["dep_star"]
    dep[k] = dep_star + 1e-5
    out = _run(with_claims(small_plan_doc, dep_lower=dep), trials=200_000)
    d = _check(out, "dep_claim")
    slot = d["slots"][k]
    assert slot["lower"] < slot["bound"] <= slot["upper"]  # the simulation alone cannot decide
    assert slot["verdict"] == "FAIL" and slot["decided_by"] == "worst-case search"
    assert d["verdict"] == "FAIL" and d["worst_slot"] == k + 1 and d["margin"] == pytest.approx(-1e-5, abs=1e-9)
    assert "1 slot(s) proved wrong by the exact worst case" in d["message"]
    assert [s["slot"] for s in d["slots"] if s["verdict"] != "PASS"] == [k + 1]
    assert out["worst_case"]["warden"]["robust_bound_invalid"] == [k + 1]
    assert check_document_errors(out) == []
    # negative control: the same slot of the honest plan passes
    assert _check(honest_check, "dep_claim")["slots"][k]["verdict"] == "PASS"


# ---------------------------------------------------------------------------- the document
def test_check_document_validates_and_records_provenance(small_plan_doc, honest_check):
    doc = honest_check
    assert check_document_errors(doc) == []
    assert doc["format"] == "covert-relay-check" and doc["version"] == "1.0"
    assert doc["plan"]["hash"] == plan_hash(small_plan_doc)
    assert doc["seed"] == 1 and doc["trials"]["warden"] == 200_000
    assert {"numpy", "scipy", "python"} <= set(doc["software"])
    assert doc["wardens"] == [{"name": "paper"}]
    verdicts = [c["verdict"] for c in doc["checks"]]
    expected = "FAIL" if "FAIL" in verdicts else "INCONCLUSIVE" if "INCONCLUSIVE" in verdicts else "PASS"
    assert doc["overall"] == expected
    requirements = {c["requirement"] for c in doc["checks"]}
    assert requirements == {"covertness", "dep_claim", "rate_R1", "rate_R2", "rate_avg"}
    for c in doc["checks"]:
        for slot in c.get("slots", []):
            if "lower" in slot:
                assert slot["lower"] <= slot["estimate"] <= slot["upper"]
    # negative controls: the schema catches a broken document
    broken = copy.deepcopy(doc)
    broken["checks"][0]["verdict"] = "MAYBE"
    assert check_document_errors(broken)
    broken = copy.deepcopy(doc)
    del broken["checks"][0]["warden"]
    assert check_document_errors(broken)
    broken = copy.deepcopy(doc)
    _check(broken, "dep_claim")["slots"][0]["decided_by"] = "guess"
    assert check_document_errors(broken)


def test_halfwidth_plans_the_trials(small_plan_doc):
    out = check_plan(small_plan_doc, make_settings(halfwidth=0.02, wardens=("paper",)))
    t = out["trials"]
    assert t["rule"].startswith("halfwidth")
    c = _check(out, "covertness.paper")
    for slot in c["slots"]:
        assert slot["upper"] - slot["lower"] <= 2 * 0.02
    zero_failure = _check(out, "rate_R2")["slots"][1]["violation_probability_upper"]
    assert zero_failure <= 0.02


@pytest.mark.timeout(120)
def test_sequential_test_stops_once_every_check_is_decided(small_plan_doc):
    budget = 2_000_000
    out = check_plan(small_plan_doc, make_settings(trials=budget, sequential=True, workers=2))
    seq = out["statistics"]["sequential"]
    assert seq["looks"] == [65536, 131072, 262144, 524288, 1048576, budget]
    assert seq["error_per_look"] == pytest.approx(0.01 / 6)
    assert seq["stopped_at"] < budget and out["trials"]["warden"] == seq["stopped_at"]
    assert all(c["verdict"] != "INCONCLUSIVE" for c in out["checks"])
    # the fixed test at the look where it stopped, but at the full error, says the same
    fixed = _run(small_plan_doc, trials=seq["stopped_at"])
    assert [c["verdict"] for c in fixed["checks"]] == [c["verdict"] for c in out["checks"]]
    # an undecidable plan runs to the budget and stays honest
    lean = check_plan(small_plan_doc, make_settings(trials=150_000, sequential=True))
    assert lean["statistics"]["sequential"]["stopped_at"] == 150_000


@pytest.mark.parametrize("trials", [1, 2])
def test_tiny_trial_counts_are_inconclusive_not_a_crash(small_plan_doc, trials):
    import json

    out = _run(small_plan_doc, trials=trials, wardens=("paper", "instantaneous", "finite", "noise-uncertainty"))
    json.dumps(out, allow_nan=False)  # every number finite
    assert check_document_errors(out) == []
    for c in out["checks"]:
        if c["requirement"] != "rate_R2":
            assert c["verdict"] == "INCONCLUSIVE", c["id"]
    # an interval this wide contains DEP* but is too coarse for the exact worst case to decide
    d = _check(out, "dep_claim")
    assert all(s["decided_by"] == "undecided" for s in d["slots"])
    assert "too wide to corroborate" in d["message"]
