"""The four warden models of docs/model.md §10 and the worst-case search: the simulation against
exact references, and what each model shows."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, special
from scipy import stats as sps

from montecarlo_fixtures import small_plan_doc  # noqa: F401  (session fixture)
from montecarlo_fixtures import with_design

from planner import model
from planner.plan import plan_from_dict
from linksim.montecarlo import check_plan, make_settings
from linksim.montecarlo.kernels import WardenJob
from linksim.montecarlo.worst_case import search_eavesdropper, search_warden
from linksim.montecarlo.trial_workers import run_jobs
from linksim.montecarlo.physics import Radio, relay_ground_gain, relay_positions, source_warden_mean_gain
from foundation.stats import sum_of_probabilities_interval
from linksim.montecarlo.wardens import (
    WardenModel, finite_sample_errors, finite_sample_optimum, instantaneous_mean_dep,
    noise_uncertainty_optimum,
)


@pytest.fixture(scope="module")
def all_wardens_check(small_plan_doc):
    settings = make_settings(trials=200_000, wardens=("paper", "instantaneous", "finite", "noise-uncertainty"),
                             finite_samples=(1, 10), seed=11)
    return check_plan(small_plan_doc, settings)


def _check(doc, check_id):
    return next(c for c in doc["checks"] if c["id"] == check_id)


def _disk_average(f, center, radius, n_r=48, n_theta=192):
    """(1/(π r²)) ∫∫_disk f dA by Gauss–Legendre in r (weight r) and the trapezoid rule in θ."""
    x, w = np.polynomial.legendre.leggauss(n_r)
    r = 0.5 * radius * (x + 1.0)
    wr = 0.5 * radius * w * r
    theta = 2 * np.pi * np.arange(n_theta) / n_theta
    pts = np.stack([center[0] + r[:, None] * np.cos(theta), center[1] + r[:, None] * np.sin(theta)], axis=-1)
    vals = f(pts)  # (n_r, n_theta)
    return float(np.sum(wr[:, None] * vals) * (2 * np.pi / n_theta) / (np.pi * radius**2))


# ---------------------------------------------------------------------------- paper warden
def test_paper_warden_dep_agrees_with_analytic_dep_star(all_wardens_check, small_plan_doc):
    """Acceptance: empirical DEP within its interval of the analytic DEP* (worst position), and
    the disk-averaged DEP within its interval of the quadrature of DEP* over the disk."""
    c = _check(all_wardens_check, "covertness.paper")
    plan = plan_from_dict(small_plan_doc)
    sc = plan.scenario
    q1, _ = relay_positions(plan)
    for s, slot in enumerate(c["slots"]):
        assert slot["false_alarms"] == 0  # τ* = σ² + P̂a: the jammer never exceeds P̂
        assert slot["lower"] <= slot["reference"] <= slot["upper"], slot
        w = np.asarray(slot["position"])
        dep_star = model.detection_error_probability(
            plan.design.P_S[s], model.ground_to_ground_mean_gain(sc.q_S, w, sc.beta0, sc.eta),
            model.air_to_ground_gain(q1[s], w, sc.H, sc.beta0), sc.P_J_max)
        assert slot["reference"] == pytest.approx(float(dep_star), abs=1e-15)

        def dep_field(pts, s=s):
            return model.detection_error_probability(
                plan.design.P_S[s], model.ground_to_ground_mean_gain(sc.q_S, pts, sc.beta0, sc.eta),
                model.air_to_ground_gain(q1[s], pts, sc.H, sc.beta0), sc.P_J_max)

        avg = _disk_average(dep_field, sc.q_W, sc.r_W)
        assert slot["disk"]["lower"] <= avg <= slot["disk"]["upper"], (s, avg, slot["disk"])
        # negative control: the DEP* of twice the source power is outside the interval
        assert not slot["lower"] <= 1 - 2 * (1 - slot["reference"]) <= slot["upper"]


# ---------------------------------------------------------------------------- instantaneous warden
def test_instantaneous_covert_outage_matches_closed_form(all_wardens_check):
    """Acceptance: per-block covert outage P(DEP < 1 - ε) = e^{-ε/λ}, and the mean per-block DEP
    1 - λ(1 - e^{-1/λ}) (docs/model.md §10), both inside the simulation's intervals."""
    c = _check(all_wardens_check, "covertness.instantaneous")
    lam = np.array([s["lambda"] for s in all_wardens_check["worst_case"]["warden"]["slots"]])
    eps = all_wardens_check["plan"]["eps"]
    for s, slot in enumerate(c["slots"]):
        out = slot["outage"]
        assert out["closed_form"] == pytest.approx(np.exp(-eps / lam[s]), rel=1e-12)
        assert out["lower"] <= out["closed_form"] <= out["upper"], out
        is_ = out["importance_sampling"]
        assert abs(is_["estimate"] / out["closed_form"] - 1) < 5 * is_["relative_error"]
        assert slot["lower"] <= float(instantaneous_mean_dep(lam[s])) <= slot["upper"]
        # about a third of the blocks are in covert outage although the mean DEP is >= 1 - ε
        assert 0.2 < out["estimate"] < 0.4
        # negative control: the closed form at twice λ is excluded
        assert not out["lower"] <= np.exp(-eps / (2 * lam[s])) <= out["upper"]


def test_rare_covert_outage_by_importance_sampling(small_plan_doc):
    """Outage far below 1e-4: naive counting sees nothing, importance sampling estimates
    e^{-ε/λ} ~ 1e-15 with a small relative error."""
    plan = plan_from_dict(small_plan_doc)
    doc = with_design(small_plan_doc, P_S=plan.design.P_S / 30.0)
    out = check_plan(doc, make_settings(trials=50_000, wardens=("instantaneous",), seed=4))
    c = _check(out, "covertness.instantaneous")
    for slot in c["slots"]:
        o = slot["outage"]
        assert o["count"] == 0 and o["reported"] == "importance_sampling"
        assert o["closed_form"] < 1e-12
        is_ = o["importance_sampling"]
        assert is_["relative_error"] < 0.05
        assert abs(is_["log10_estimate"] - np.log10(o["closed_form"])) < 5 * is_["relative_error"] / np.log(10)


# ---------------------------------------------------------------------------- finite warden
def _single_slot_job(small_plan_doc, wm, lam, trials, sigma2=None, threshold=None):
    """A one-slot worst-position simulation job with P_S set so that λ = b/(P̂a) takes ``lam``."""
    plan = plan_from_dict(small_plan_doc)
    radio = Radio.of(plan)
    if sigma2 is not None:
        radio = Radio(**{**radio.__dict__, "sigma2": sigma2})
    q1, _ = relay_positions(plan)
    worst = search_warden(radio, q1[:1], plan.design.P_S[:1], make_settings())
    a = float(relay_ground_gain(radio, q1[0], worst.position[0]))
    g = float(source_warden_mean_gain(radio, worst.position[0]))
    P_S = lam * radio.P_J_max * a / g
    return radio, a, P_S * g, WardenJob(model=wm, placement="worst", trials=trials, relay=q1[:1],
                                             P_S=np.array([P_S]), radio=radio, position=worst.position,
                                             threshold=np.array([threshold]))


def test_finite_sample_errors_match_adaptive_quadrature():
    a, PJ, s2 = 6.4e-8, 1.0, 1e-12
    for lam, n, t in [(0.3, 1, 0.3), (0.3, 10, 0.45), (0.01, 1000, 0.5), (0.01, 3, 0.04)]:
        b, A = lam * PJ * a, PJ * a
        tau = t * A
        fa, md = finite_sample_errors(tau, n, a, b, PJ, s2)
        pts_fa = [(tau - s2) / A] if 0 < (tau - s2) / A < 1 else None
        pts_md = [(tau - b - s2) / A] if 0 < (tau - b - s2) / A < 1 else None
        ref_fa = integrate.quad(lambda u: special.gammaincc(n, n * tau / (A * u + s2)), 0, 1,
                                points=pts_fa, limit=400, epsabs=1e-14)[0]
        ref_md = integrate.quad(lambda u: special.gammainc(n, n * tau / (A * u + b + s2)), 0, 1,
                                points=pts_md, limit=400, epsabs=1e-14)[0]
        assert fa == pytest.approx(ref_fa, abs=1e-11)
        assert md == pytest.approx(ref_md, abs=1e-11)


def test_gamma_statistic_is_the_radiometer_average_of_n_complex_samples():
    """The finite warden draws (1/n)Σ|y_i|² as Gamma(n, p/n): check against explicit samples."""
    rng = np.random.default_rng(2)
    n, p, m = 4, 3.0, 20000
    y = np.sqrt(p / 2) * (rng.standard_normal((m, n)) + 1j * rng.standard_normal((m, n)))
    stat = np.mean(np.abs(y) ** 2, axis=1)
    assert sps.kstest(stat, sps.gamma(a=n, scale=p / n).cdf).pvalue > 1e-3
    assert sps.kstest(stat, sps.gamma(a=n + 1, scale=p / (n + 1)).cdf).pvalue < 1e-6  # negative control


def test_finite_warden_dep_decreases_toward_dep_star(small_plan_doc):
    """Acceptance: the n-sample warden's DEP falls toward DEP* = 1 - λ as n grows; every
    simulated DEP is inside its interval of the exact finite-n curve."""
    lam, trials = 0.3, 400_000
    ns = (1, 3, 10, 1000)
    estimates, exact = [], []
    for n in ns:
        radio, a, b, _ = _single_slot_job(small_plan_doc, WardenModel("finite", samples=n), lam, trials, threshold=0.0)
        tau, dep = finite_sample_optimum(n, a, b, radio.P_J_max, radio.sigma2)
        *_, job = _single_slot_job(small_plan_doc, WardenModel("finite", samples=n), lam, trials, threshold=tau)
        t = run_jobs([job], seed=3, chunk=8192)[0]
        fa, md = int(t.get_count("false_alarms")[0]), int(t.get_count("misses")[0])
        lo, hi = sum_of_probabilities_interval(fa, md, trials, 0.01)
        assert lo <= dep <= hi, (n, dep, lo, hi)
        estimates.append((fa + md) / trials)
        exact.append(dep)
    assert all(x > y for x, y in zip(estimates, estimates[1:]))  # decreasing in n
    assert all(x > y for x, y in zip(exact, exact[1:]))
    assert exact[0] - (1 - lam) > 0.1  # a one-sample warden is much weaker
    assert exact[-1] == pytest.approx(1 - lam, abs=1e-9)  # DEP* reached
    assert lo <= 1 - lam <= hi
    # at the plan's own λ (about 0.9 ε) the effect is gone already at n = 10
    plan = plan_from_dict(small_plan_doc)
    worst = search_warden(Radio.of(plan), relay_positions(plan)[0], plan.design.P_S, make_settings())
    a0 = float(worst.gain_RW[0])
    b0 = float(plan.design.P_S[0] * worst.mean_gain_SW[0])
    sc = plan.scenario
    assert finite_sample_optimum(10, a0, b0, sc.P_J_max, sc.sigma2)[1] - worst.dep_star[0] < 1e-9
    assert finite_sample_optimum(1, a0, b0, sc.P_J_max, sc.sigma2)[1] - worst.dep_star[0] > 1e-4


def test_finite_warden_in_the_check_never_beats_dep_star(all_wardens_check):
    paper = _check(all_wardens_check, "covertness.paper")
    for n in (1, 10):
        c = _check(all_wardens_check, f"covertness.finite.n{n}")
        for slot, ref in zip(c["slots"], paper["slots"]):
            assert slot["reference"] >= ref["reference"] - 1e-12
            assert slot["lower"] <= slot["reference"] <= slot["upper"]


# ---------------------------------------------------------------------------- noise uncertainty
def test_noise_uncertainty_helps_only_when_it_rivals_the_jamming_range(small_plan_doc, all_wardens_check):
    """Measured, not assumed: with the uniform jammer, noise uncertainty leaves DEP = 1 - λ as
    long as σ²(10^{ρ/10} - 10^{-ρ/10}) <= P̂a - b (the default scenario is 48 dB inside that);
    only beyond it does DEP rise above DEP* (docs/model.md §10 says it always raises DEP)."""
    c = _check(all_wardens_check, "covertness.noise-uncertainty")
    paper = _check(all_wardens_check, "covertness.paper")
    for slot, ref in zip(c["slots"], paper["slots"]):
        assert slot["reference"] == pytest.approx(ref["reference"], abs=1e-9)
        assert slot["lower"] <= slot["reference"] <= slot["upper"]
    lam, trials, rho = 0.3, 400_000, 3.0
    radio, a, b, _ = _single_slot_job(small_plan_doc, WardenModel("noise-uncertainty", rho_dB=rho), lam, trials)
    sigma2 = radio.P_J_max * a  # noise as strong as the whole jamming range
    tau, dep = noise_uncertainty_optimum(rho, a, b, radio.P_J_max, sigma2)
    *_, job = _single_slot_job(small_plan_doc, WardenModel("noise-uncertainty", rho_dB=rho), lam, trials,
                                     sigma2=sigma2, threshold=tau)
    t = run_jobs([job], seed=8, chunk=8192)[0]
    fa, md = int(t.get_count("false_alarms")[0]), int(t.get_count("misses")[0])
    lo, hi = sum_of_probabilities_interval(fa, md, trials, 0.01)
    assert lo <= dep <= hi
    assert dep > (1 - lam) + 0.05 and lo > 1 - lam  # the rise, shown by simulation
    # below the limit the noise-uncertain warden is exactly as good as the paper's
    spread = radio.P_J_max * a * (1 - lam) / (10 ** (rho / 10) - 10 ** (-rho / 10))
    assert noise_uncertainty_optimum(rho, a, b, radio.P_J_max, 0.9 * spread)[1] == pytest.approx(1 - lam, abs=1e-9)


# ---------------------------------------------------------------------------- worst-case search
def test_warden_search_beats_a_brute_force_grid_and_every_draw(small_plan_doc, all_wardens_check):
    plan = plan_from_dict(small_plan_doc)
    radio = Radio.of(plan)
    q1, _ = relay_positions(plan)
    worst = search_warden(radio, q1, plan.design.P_S, make_settings())
    r = np.linspace(0, radio.r_W, 301)[:, None]
    th = np.linspace(0, 2 * np.pi, 1201)[None, :]
    pts = np.stack([radio.q_W[0] + r * np.cos(th), radio.q_W[1] + r * np.sin(th)], axis=-1).reshape(-1, 2)
    for s in range(plan.scenario.N1):
        lam = plan.design.P_S[s] * source_warden_mean_gain(radio, pts) / (radio.P_J_max * relay_ground_gain(radio, q1[s], pts))
        assert worst.lam[s] >= lam.max() * (1 - 1e-12)
        assert np.hypot(*(worst.position[s] - np.asarray(radio.q_W))) <= radio.r_W * (1 + 1e-12)
    for slot, w in zip(_check(all_wardens_check, "covertness.paper")["slots"], worst.lam):
        assert slot["disk"]["worst_drawn"]["lambda"] <= w * (1 + 1e-12)


def test_eavesdropper_search_finds_the_nearest_point_of_the_disk(small_plan_doc):
    plan = plan_from_dict(small_plan_doc)
    radio = Radio.of(plan)
    _, q2 = relay_positions(plan)
    worst = search_eavesdropper(radio, q2, plan.design.P_R, plan.design.alpha, make_settings())
    center = np.asarray(radio.q_E)
    for s in range(plan.scenario.N2):
        d = q2[s] - center
        expected = center + radio.r_E * d / np.linalg.norm(d)
        assert np.linalg.norm(worst.position[s] - expected) < 1e-4
