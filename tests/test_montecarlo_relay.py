"""The relay's own position error r_R in the Monte-Carlo verifier (docs/model.md §10): the
relay drawn and searched in its disk jointly with the warden and the eavesdropper, and nothing
changed when r_R = 0."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from montecarlo_fixtures import small_plan_doc  # noqa: F401  (session fixture)
from montecarlo_fixtures import SMALL, moved_from_warden

from planner import model
from planner.certify import certification_margin
from foundation.io import write_json_atomic
from planner.plan import plan_from_dict, plan_hash, plan_to_dict
from planner.scenario import build_scenario
from planner.plan import solve_plan
from linksim.montecarlo import check_document_errors, check_plan, make_settings
from linksim.montecarlo.worst_case import search_eavesdropper, search_warden, source_relay_worst, worst_secrecy_rate
from linksim.montecarlo.trial_workers import run_jobs
from linksim.montecarlo.disks import (
    farthest_in_disk, maximize_over_disks, nearest_in_disk, search_points, uniform_disk, uniform_disk_into,
)
from linksim.montecarlo.kernels import WardenJob
from linksim.montecarlo.physics import (
    Radio, link_capacity, relay_ground_gain, relay_positions, secrecy_rate, source_warden_mean_gain,
)
from foundation.stats import sum_of_probabilities_interval
from linksim.montecarlo.wardens import WardenModel

PIN = Path(__file__).resolve().parent / "data" / "check_small_ben2_r_R0.json"

#: The check whose document (without ``software``) is pinned in PIN: every simulation job kind
#: (worst and disk placements, importance sampling, finite and noise-uncertain wardens, both
#: rate jobs), two seeding blocks.
PIN_SETTINGS = dict(trials=70_000, seed=5, wardens=("paper", "instantaneous", "finite", "noise-uncertainty"),
                    finite_samples=(1, 10), outage_max=0.05)


#: Keys the relay disk added to the check document (the relay's position wherever a position is
#: reported, the scenario's r_R); everything else must be as pinned.
RELAY_KEYS = {"r_R", "relay", "relay_position", "relay_positions", "min_drawn_relay_position", "search_relay_position"}


def _differences(expected, actual, path=""):
    """Paths at which two JSON values differ (floats compared exactly; keys of RELAY_KEYS that
    only ``actual`` has are not differences)."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        keys = sorted(set(expected) | (set(actual) - RELAY_KEYS))
        return [d for k in keys for d in _differences(expected.get(k), actual.get(k), f"{path}/{k}")]
    if isinstance(expected, list) and isinstance(actual, list) and len(expected) == len(actual):
        return [d for i, (e, a) in enumerate(zip(expected, actual)) for d in _differences(e, a, f"{path}/{i}")]
    return [] if expected == actual and type(expected) is type(actual) else [f"{path}: {expected!r} -> {actual!r}"]


def test_without_relay_error_every_number_is_as_pinned(small_plan_doc):
    """r_R = 0: the check document is identical to the last digit to the one pinned (same random
    streams, same searches: the relay disk draws and searches nothing)."""
    assert small_plan_doc["scenario"]["r_R"] == 0
    expected = json.loads(PIN.read_text())
    assert expected["plan"]["hash"] == plan_hash(small_plan_doc), \
        "the planner's small ben2 plan changed: the pin is about the verifier, re-record it only then"
    out = check_plan(small_plan_doc, make_settings(**PIN_SETTINGS))
    out.pop("software")
    diff = _differences(expected, json.loads(json.dumps(out)))
    assert not diff, f"{len(diff)} differences, first: {diff[:5]}"
    # negative control: one ulp anywhere is a difference
    nudged = copy.deepcopy(expected)
    slot = nudged["worst_case"]["eavesdropper"]["slots"][3]
    slot["rate_min"] = float(np.nextafter(slot["rate_min"], np.inf))
    assert _differences(expected, nudged) == [
        f"/worst_case/eavesdropper/slots/3/rate_min: {expected['worst_case']['eavesdropper']['slots'][3]['rate_min']!r}"
        f" -> {slot['rate_min']!r}"]


def test_without_relay_error_every_relay_position_is_the_waypoint(small_plan_doc):
    out = check_plan(small_plan_doc, make_settings(trials=2_000, wardens=("paper",)))
    plan = plan_from_dict(small_plan_doc)
    q1, q2 = relay_positions(plan)
    assert out["plan"]["r_R"] == 0 and out["worst_case"]["relay"]["radius"] == 0
    assert [s["relay_position"] for s in out["worst_case"]["warden"]["slots"]] == q1.tolist()
    assert [s["relay_position"] for s in out["worst_case"]["eavesdropper"]["slots"]] == q2.tolist()
    assert [s["relay_position"] for s in _check(out, "rate_R1")["slots"]] == q1.tolist()
    r2 = _check(out, "rate_R2")["slots"]
    assert [s["search_relay_position"] for s in r2] == q2.tolist()
    assert all(s["min_drawn_relay_position"] is None for s in r2)  # nothing drawn for the relay
    assert all(s["disk"]["worst_drawn"]["relay_position"] is None for s in _check(out, "covertness.paper")["slots"])
    assert check_document_errors(out) == []


# ---------------------------------------------------------------------------- plans and relay error
#: The relay position error of the plans below, m.
R_R = 10.0


def _check(doc, check_id):
    return next(c for c in doc["checks"] if c["id"] == check_id)


@pytest.fixture(scope="module")
def ben1_doc():
    """Ben1 of the small scenario, r_R = 0: its last phase-1 slots are within 2 % of the covert
    bound at the true worst warden position."""
    return plan_to_dict(solve_plan(build_scenario(overrides=SMALL), "ben1"))


@pytest.fixture(scope="module")
def relay_plan_doc():
    """Ben1 planned for a relay error of R_R, with the margin ``--certify 1000000`` would choose."""
    margin, _ = certification_margin(build_scenario(overrides=SMALL), 1_000_000)
    return plan_to_dict(solve_plan(build_scenario(overrides=SMALL + (f"covert_margin={margin}", f"r_R={R_R}")), "ben1"))


@pytest.fixture(scope="module")
def relay_plan_check(relay_plan_doc):
    return check_plan(relay_plan_doc, make_settings(trials=1_000_000, wardens=("paper", "instantaneous")))


def _distance(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.hypot(*(a - b).T)


def test_plan_designed_for_the_relay_error_passes_every_check(relay_plan_doc, relay_plan_check):
    out = relay_plan_check
    assert out["plan"]["r_R"] == R_R and check_document_errors(out) == []
    for c in out["checks"]:
        assert c["verdict"] == "PASS", (c["id"], c["message"])
    plan = plan_from_dict(relay_plan_doc)
    q1, q2 = relay_positions(plan)
    sc = plan.scenario
    # the worst cases put the relay on its disk boundary: away from the warden, away from S, and
    # where the secrecy rate is smallest (toward E, away from D)
    ww = out["worst_case"]["warden"]["slots"]
    relay, warden = np.array([s["relay_position"] for s in ww]), np.array([s["position"] for s in ww])
    assert np.allclose(_distance(relay, q1), R_R, rtol=1e-12)
    assert np.allclose(_distance(relay, warden), _distance(q1, warden) + R_R, rtol=1e-12)
    r1 = np.array([s["relay_position"] for s in _check(out, "rate_R1")["slots"]])
    assert np.allclose(_distance(r1, sc.q_S), _distance(q1, sc.q_S) + R_R, rtol=1e-12)
    ew = out["worst_case"]["eavesdropper"]["slots"]
    relay_e = np.array([s["relay_position"] for s in ew])
    assert np.allclose(_distance(relay_e, q2), R_R, rtol=1e-9)
    # every drawn relay position lies in its disk
    drawn = [s["disk"]["worst_drawn"]["relay_position"] for s in _check(out, "covertness.paper")["slots"]]
    assert np.all(_distance(drawn, q1) <= R_R * (1 + 1e-6))
    drawn = [s["min_drawn_relay_position"] for s in _check(out, "rate_R2")["slots"]]
    assert np.all(_distance(drawn, q2) <= R_R * (1 + 1e-6))
    assert "every relay position within r_R" in _check(out, "covertness.paper")["bound"]
    # no drawn (warden, relay) pair beats the joint worst case; drawn pairs come within 1 % of it
    for cid in ("covertness.paper", "covertness.instantaneous"):
        c = _check(out, cid)
        assert "WARNING" not in c["message"]
        for slot, w in zip(c["slots"], ww):
            assert w["lambda"] * 0.99 < slot["disk"]["worst_drawn"]["lambda"] <= w["lambda"] * (1 + 1e-9)


def test_phase1_waypoints_moved_farther_from_the_warden_fail_covertness(relay_plan_doc, relay_plan_check):
    """The plan's claims hold for a relay within r_R of its waypoints; moved 2 r_R away from q̂_W
    the relay jams the warden more weakly than its own disk allows, and the check says so."""
    moved = moved_from_warden(relay_plan_doc, 2 * R_R)
    out = check_plan(moved, make_settings(trials=1_000_000, wardens=("paper",)), allow_edited=True)
    assert out["plan"]["integrity"] == "edited"
    c = _check(out, "covertness.paper")
    assert c["verdict"] == "FAIL" and c["margin"] < 0 and out["overall"] == "FAIL", c["message"]
    bad = [s["slot"] for s in c["slots"] if s["verdict"] == "FAIL"]
    assert bad and out["worst_case"]["warden"]["covert_violations"]
    assert set(bad) <= set(out["worst_case"]["warden"]["covert_violations"])  # the search shows them too
    assert "and relay at (" in c["message"]
    assert _check(out, "dep_claim")["verdict"] == "FAIL"  # its claimed dep_lower is wrong as well
    # negative control: the plan as designed passes the same check
    assert _check(relay_plan_check, "covertness.paper")["verdict"] == "PASS"
    assert relay_plan_check["worst_case"]["warden"]["covert_violations"] == []


def test_plan_without_relay_error_checked_with_it_fails(ben1_doc):
    """Claims computed for a relay at its waypoints, checked with the relay anywhere within R_R:
    the relay disk lets the worst case and the simulation find the violations."""
    edited = copy.deepcopy(ben1_doc)
    edited["scenario"]["r_R"] = R_R
    out = check_plan(edited, make_settings(trials=2_000_000, wardens=("paper",)), allow_edited=True)
    c = _check(out, "covertness.paper")
    assert c["verdict"] == "FAIL", c["message"]
    violations = out["worst_case"]["warden"]["covert_violations"]
    assert [s["slot"] for s in c["slots"] if s["verdict"] == "FAIL"] and violations
    for cid in ("dep_claim", "rate_R1", "rate_R2", "rate_avg"):
        assert _check(out, cid)["verdict"] == "FAIL", cid
    assert "and the relay at (" in _check(out, "rate_R2")["message"]
    # negative control: the same plan checked as designed (r_R = 0) shows no covert violation
    honest = check_plan(ben1_doc, make_settings(trials=200_000, wardens=("paper",)))
    assert honest["worst_case"]["warden"]["covert_violations"] == []
    assert _check(honest, "covertness.paper")["verdict"] != "FAIL"
    assert all(_check(honest, cid)["verdict"] == "PASS" for cid in ("rate_R1", "rate_R2", "rate_avg"))


# ---------------------------------------------------------------------------- the joint search
def _disk_samples(rng, center, radius, n):
    """n points uniform in the disk and n on its boundary, (2n, 2)."""
    r = radius * np.sqrt(rng.random(n))
    t = 2 * np.pi * rng.random(2 * n)
    r = np.concatenate([r, np.full(n, radius)])
    return np.asarray(center, dtype=float) + r[:, None] * np.stack([np.cos(t), np.sin(t)], axis=-1)


def test_warden_search_is_the_joint_worst_over_both_disks(relay_plan_doc):
    plan = plan_from_dict(relay_plan_doc)
    radio = Radio.of(plan)
    q1, _ = relay_positions(plan)
    worst = search_warden(radio, q1, plan.design.P_S, make_settings())
    rng = np.random.default_rng(7)
    w = _disk_samples(rng, radio.q_W, radio.r_W, 50_000)
    g_sw = source_warden_mean_gain(radio, w)
    fixed = search_warden(replace(radio, r_R=0.0), q1, plan.design.P_S, make_settings())
    for s in range(len(q1)):
        relay = _disk_samples(rng, q1[s], R_R, 50_000)
        lam = plan.design.P_S[s] * g_sw / (radio.P_J_max * relay_ground_gain(radio, relay, w))
        assert lam.max() <= worst.lam[s] * (1 + 1e-9)  # no random pair beats the search
        assert lam.max() > worst.lam[s] * (1 - 2e-3)  # and random pairs come close to it
        # negative control: the search that leaves the relay at its waypoint is beaten
        assert lam.max() > fixed.lam[s] * 1.01


def test_eavesdropper_search_is_the_joint_worst_over_both_disks(relay_plan_doc):
    plan = plan_from_dict(relay_plan_doc)
    radio = Radio.of(plan)
    _, q2 = relay_positions(plan)
    P_R = plan.design.P_R
    worst = search_eavesdropper(radio, q2, P_R, plan.design.alpha, make_settings())
    rng = np.random.default_rng(8)
    e = _disk_samples(rng, radio.q_E, radio.r_E, 50_000)
    at_waypoint = secrecy_rate(radio, P_R, q2, nearest_in_disk(np.asarray(radio.q_E), radio.r_E, q2))
    for s in range(len(q2)):
        if P_R[s] == 0:
            continue
        relay = _disk_samples(rng, q2[s], R_R, 50_000)
        rates = secrecy_rate(radio, P_R[s], relay, e)
        tol = 1e-9 * abs(worst.rate[s])
        assert rates.min() >= worst.rate[s] - tol  # no random pair beats the search
        assert float(secrecy_rate(radio, P_R[s], worst.relay[s], worst.position[s])) == pytest.approx(worst.rate[s])
        # negative control: the relay at its waypoint (with E at its nearest point) is beaten
        assert rates.min() < at_waypoint[s] - 1e3
    # the phase-2 average: at its eavesdropper position no random relay position beats any slot's
    e_avg = worst.average_position
    assert worst.average == pytest.approx(float(model.phase2_average_rate(plan.design.alpha, worst.average_rates)))
    arc, _ = worst_secrecy_rate(radio, P_R, q2, np.broadcast_to(e_avg, q2.shape))
    for s in range(len(q2)):
        relay = _disk_samples(rng, q2[s], R_R, 50_000)
        assert secrecy_rate(radio, P_R[s], relay, e_avg).min() >= worst.average_rates[s] - 1e-9 * abs(arc[s])
        assert worst.average_rates[s] <= arc[s]  # the full search refines the arc's candidates
        assert _distance(worst.average_relay[s], q2[s]) <= R_R * (1 + 1e-9)


def test_relay_farthest_from_the_source_is_the_weakest_source_link(relay_plan_doc):
    plan = plan_from_dict(relay_plan_doc)
    radio = Radio.of(plan)
    q1, _ = relay_positions(plan)
    worst = source_relay_worst(radio, q1)
    rng = np.random.default_rng(9)
    for s in range(len(q1)):
        gains = relay_ground_gain(radio, _disk_samples(rng, q1[s], R_R, 20_000), np.asarray(radio.q_S))
        g = float(relay_ground_gain(radio, worst[s], np.asarray(radio.q_S)))
        assert gains.min() >= g * (1 - 1e-12) and gains.min() < g * (1 + 1e-4)
        # the waypoint's gain is larger by ((d + r_R)² + H²)/(d² + H²), d its distance to S
        d = float(_distance(q1[s], radio.q_S))
        ratio = float(relay_ground_gain(radio, q1[s], np.asarray(radio.q_S))) / g
        assert ratio == pytest.approx(((d + R_R) ** 2 + radio.H**2) / (d**2 + radio.H**2), rel=1e-12) and ratio > 1.01


def test_disk_helpers_give_the_extreme_points():
    c = np.array([3.0, -1.0])
    p = np.array([[10.0, -1.0], [3.0, 5.0], [3.5, -1.0], [3.0, -1.0]])
    assert np.allclose(farthest_in_disk(c, 2.0, p), [[1.0, -1.0], [3.0, -3.0], [1.0, -1.0], [5.0, -1.0]])
    assert np.allclose(nearest_in_disk(c, 2.0, p), [[5.0, -1.0], [3.0, 1.0], [3.5, -1.0], [3.0, -1.0]])
    assert np.array_equal(farthest_in_disk(c, 0.0, p), np.broadcast_to(c, p.shape))  # exactly the centre
    assert np.array_equal(nearest_in_disk(c, 0.0, p), np.broadcast_to(c, p.shape))
    # in-place draws: uniform_disk's rule to ~1e-7 of the radius
    rng = np.random.default_rng(3)
    u1, u2 = rng.random(4096), rng.random(4096, dtype=np.float32)
    x, y = uniform_disk(c, 5.0, u1, u2.astype(float))
    out = uniform_disk_into(c, 5.0, u1.copy(), u2.copy(), np.empty((2, 4096)), np.empty(4096, np.float32))
    assert out.shape == (4096, 2)
    assert np.max(np.hypot(out[:, 0] - x, out[:, 1] - y)) < 5.0 * 1e-6
    assert np.max(np.hypot(out[:, 0] - x, out[:, 1] - y)) > 0  # single-precision directions: not identical


# ---------------------------------------------------------------------------- the draws
def test_disk_job_draws_the_relay_uniformly_in_its_disk(relay_plan_doc):
    """The paper warden's disk-averaged DEP with the relay drawn too: the mean over a relay
    uniform in a disk of radius r of |R - w|² is |q - w|² + r²/2, so the exact average is a
    quadrature over the warden disk alone; with a large r it is told apart from r = 0."""
    plan = plan_from_dict(relay_plan_doc)
    radio = replace(Radio.of(plan), r_R=120.0)
    q1, _ = relay_positions(plan)
    P_S, trials = plan.design.P_S, 1_000_000
    job = WardenJob(model=WardenModel("paper"), placement="disk", trials=trials, relay=q1, P_S=P_S,
                              radio=radio)
    t = run_jobs([job], seed=2, chunk=8192)[0]
    fa, md = t.get_count("false_alarms"), t.get_count("misses")
    x, w = np.polynomial.legendre.leggauss(48)
    rho = 0.5 * radio.r_W * (x + 1)
    theta = 2 * np.pi * np.arange(192) / 192
    pts = np.asarray(radio.q_W) + rho[:, None, None] * np.stack([np.cos(theta), np.sin(theta)], -1)[None]
    weight = (0.5 * radio.r_W * w * rho)[:, None] * (2 * np.pi / 192) / (np.pi * radio.r_W**2)
    g_sw = source_warden_mean_gain(radio, pts)
    for s in range(len(q1)):
        lo, hi = sum_of_probabilities_interval(int(fa[s]), int(md[s]), trials, 0.001)
        d2 = np.sum((pts - q1[s]) ** 2, axis=-1)

        def mean_dep(spread, s=s, d2=d2):
            return float(np.sum(weight * (1 - P_S[s] * g_sw * (d2 + spread + radio.H**2) / (radio.P_J_max * radio.beta0))))

        assert lo <= mean_dep(radio.r_R**2 / 2) <= hi, s
        assert not lo <= mean_dep(0.0) <= hi, s  # negative control: the relay at its waypoint
    assert int(fa.sum()) == 0


def test_drawn_secrecy_witness_is_one_relay_position_for_both_links(relay_plan_doc, relay_plan_check):
    plan = plan_from_dict(relay_plan_doc)
    radio = Radio.of(plan)
    _, q2 = relay_positions(plan)
    for k, slot in enumerate(_check(relay_plan_check, "rate_R2")["slots"]):
        if plan.design.P_R[k] == 0:
            continue
        e, r = slot["min_drawn_position"], slot["min_drawn_relay_position"]
        rate = float(secrecy_rate(radio, plan.design.P_R[k], r, e))
        assert rate - slot["claim"] == pytest.approx(slot["min_drawn_margin"], abs=1e-6)
        # negative control: with R->D from the waypoint the witness would not reproduce the margin
        mixed = float(link_capacity(plan.design.P_R[k], relay_ground_gain(radio, q2[k], np.asarray(radio.q_D)),
                                    radio.sigma2, radio.B)
                      - link_capacity(plan.design.P_R[k], relay_ground_gain(radio, r, e), radio.sigma2, radio.B))
        assert abs(mixed - rate) > 1.0


def test_relay_draws_do_not_depend_on_chunks_or_workers(relay_plan_doc):
    base = dict(trials=70_000, seed=3, wardens=("paper", "instantaneous"))
    one = check_plan(relay_plan_doc, make_settings(**base, chunk_size=1024, workers=1))
    two = check_plan(relay_plan_doc, make_settings(**base, chunk_size=8192, workers=2))
    one.pop("software"), two.pop("software")
    assert one == two
    other = check_plan(relay_plan_doc, make_settings(**{**base, "seed": 4}))
    other.pop("software")
    assert _differences(one, other)  # negative control: the seed does change the draws


def test_maximize_over_disks_finds_boundary_and_interior_maxima_row_by_row():
    """One disk per row: the nearest point of each disk to a target, on the boundary (target
    outside) or inside (target inside); the grid alone is off by up to a grid step."""
    centers = np.array([[0.0, 0.0], [100.0, -50.0], [3.0, 4.0]])
    targets = np.array([[37.0, 11.0], [101.3, -48.9], [3.0, 4.0 + 1e-3]])

    def closeness(points):
        return -np.sum((points - targets[:, None, :]) ** 2, axis=-1)

    opt = maximize_over_disks(closeness, centers, 5.0, rings=4, angles=16, boundary=36)
    expected = nearest_in_disk(centers, 5.0, targets)
    assert np.allclose(opt.position, expected, atol=1e-6, rtol=0)  # a maximum is flat: ~sqrt(eps) in position
    assert np.allclose(opt.value, closeness(expected[:, None, :])[:, 0], rtol=1e-12, atol=1e-12)
    assert np.all(_distance(opt.position, centers) <= 5.0 * (1 + 1e-12))
    grid, _ = search_points((0.0, 0.0), 5.0, 4, 16, 36)
    grid_best = closeness(centers[:, None, :] + grid[None]).max(axis=1)
    assert np.all(opt.value >= grid_best) and np.any(grid_best < opt.value - 1e-3)  # refinement matters
    # radius 0: the centres themselves
    assert np.array_equal(maximize_over_disks(closeness, centers, 0.0).position, centers)


def test_cli_fails_the_moved_copy_only_when_edits_are_allowed(relay_plan_doc, tmp_path):
    """``python -m linksim check moved.json --allow-edited`` exits 1 (FAIL) naming covertness;
    without --allow-edited the edited plan is bad input (exit 2)."""
    write_json_atomic(moved_from_warden(relay_plan_doc, 2 * R_R), tmp_path / "moved.json")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parent.parent))

    def run(*args):
        return subprocess.run([sys.executable, "-m", "linksim", "check", "moved.json", "--warden", "paper",
                               "--trials", "1000000", *args], cwd=tmp_path, env=env, capture_output=True,
                              text=True, timeout=300)

    proc = run("--allow-edited")
    assert proc.returncode == 1, proc.stderr
    row = next(x for x in proc.stdout.splitlines() if x.startswith("covertness.paper"))
    assert row.split()[1] == "FAIL", proc.stdout
    refused = run()
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
