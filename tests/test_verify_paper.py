"""The paper reproduction: claim tests (with negative controls) and a small end-to-end run."""

from __future__ import annotations

import json

import matplotlib.image as mpimg
import pytest

from verify.paper import reproduce_paper
from verify.paper.claims import consistency_checks, evaluate_claims, falls, rises, rises_then_falls, rises_then_levels
from verify.paper.sweeps import Sweep, paper_points


def test_trend_tests_accept_and_reject():
    assert rises([1.0, 1.2, 1.5])[0]
    assert not rises([1.0, 1.0, 1.0])[0]  # flat is not rising
    assert not rises([1.0, 1.3, 1.1, 1.5])[0]  # a real drop on the way
    assert falls([3.0, 2.0, 1.0])[0] and not falls([3.0, 3.5, 1.0])[0]
    x = [1, 2, 3, 4, 5, 6]
    assert rises_then_levels(x, [1.0, 1.5, 1.8, 1.9, 1.95, 1.96])[0]
    assert not rises_then_levels(x, [1.0, 1.01, 1.02, 1.2, 1.5, 2.0])[0]  # accelerating, not levelling
    assert rises_then_falls(x, [1.0, 2.0, 3.0, 2.5, 2.0, 1.5])[0]
    assert not rises_then_falls(x, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])[0]  # maximum at the end
    assert not rises_then_falls(x, [6.0, 5.0, 4.0, 3.0, 2.0, 1.0])[0]  # maximum at the start


def test_paper_points_share_the_default_point():
    base = {"T": 100.0, "eps": 0.01, "r_W": 15.0, "r_E": 15.0, "P_J_max": 1.0}
    sweeps = (Sweep("fig05", "eps", (0.005, 0.01), "ε"), Sweep("fig08", "r_j", (0.0, 15.0), "r (m)"))
    points = paper_points(base, sweeps, (50.0, 100.0))
    # T = 100 s, eps = 0.01 and r_j = 15 m are the base values: all three are the default point ""
    assert points == {"T=50": {"T": 50.0}, "": {}, "eps=0.005": {"eps": 0.005},
                      "r_E=0,r_W=0": {"r_W": 0.0, "r_E": 0.0}}


def _record(phi, alpha=0.3, trace=(1.0, 2.0)):
    return {"status": "done", "metrics": {"cse": phi, "alpha": alpha},
            "plan": {"trace": [{"iteration": i, "cse": v} for i, v in enumerate(trace)]}}


def test_claims_are_reproduced_or_not_by_the_numbers():
    base = {"T": 100.0, "eps": 0.01, "xi": 0.01}
    sweeps = (Sweep("fig05", "eps", (0.005, 0.01, 0.02, 0.05), "ε"),)
    good = {}
    for scheme, scale in (("prop", 3.0), ("ben1", 2.0), ("ben2", 1.0)):
        for eps, phi in ((0.005, 1.0), (0.02, 1.8), (0.05, 1.9)):
            good[(f"eps={eps:g}", scheme)] = _record(scale * phi)
        good[("", scheme)] = _record(scale * 1.5, trace=[0.5] + [1.0] * 5)  # also the T = 100 s point
    claims = {c["id"]: c for c in evaluate_claims(good, base, sweeps, (100.0,))}
    assert claims["eps-rise-level-prop"]["status"] == "reproduced"
    assert claims["prop-best"]["status"] == "reproduced"
    assert claims["convergence-stop"]["status"] == "reproduced"
    assert claims["fig06-observation-frequencies"]["status"] == "not reproducible as stated"
    bad = dict(good)
    bad[("eps=0.05", "ben1")] = _record(10.0)  # Ben1 above Prop there, and not levelling off
    bad[("", "prop")] = _record(4.5, trace=list(range(1, 30)))  # 28 iterations
    claims = {c["id"]: c for c in evaluate_claims(bad, base, sweeps, (100.0,))}
    assert claims["prop-best"]["status"] == "not reproduced"
    assert "eps=0.05" in claims["prop-best"]["numbers"]
    assert claims["eps-rise-level-ben1"]["status"] == "not reproduced"
    assert claims["convergence-stop"]["status"] == "not reproduced" and "28" in claims["convergence-stop"]["numbers"]


def test_consistency_checks_flag_a_worse_local_optimum():
    base = {"eps": 0.01, "r_W": 15.0, "r_E": 15.0}
    sweeps = (Sweep("fig05", "eps", (0.005, 0.01, 0.05), "ε"), Sweep("fig08", "r_j", (5.0, 15.0, 30.0), "r"))
    results = {}
    for scheme in ("prop", "ben1", "ben2"):
        results[("eps=0.005", scheme)] = _record(1.0)
        results[("", scheme)] = _record(1.2)
        results[("eps=0.05", scheme)] = _record(1.3)
        results[("r_E=5,r_W=5", scheme)] = _record(1.4)
        results[("r_E=30,r_W=30", scheme)] = _record(1.1)
    checks = {c["id"]: c for c in consistency_checks(results, base, sweeps)}
    assert all(c["status"] == "holds" for c in checks.values()) and len(checks) == 6
    results[("eps=0.05", "prop")] = _record(1.15)  # worse than the ε = 0.01 plan, feasible at 0.05
    results[("r_E=30,r_W=30", "ben2")] = _record(1.25)  # better with larger disks: impossible
    checks = {c["id"]: c for c in consistency_checks(results, base, sweeps)}
    assert checks["monotone-eps-prop"]["status"] == "violated" and "0.05" in checks["monotone-eps-prop"]["numbers"]
    assert checks["monotone-r_j-ben2"]["status"] == "violated"
    assert checks["monotone-eps-ben1"]["status"] == "holds"


@pytest.mark.timeout(240)
def test_small_paper_reproduction_writes_every_figure_and_the_claims(tmp_path):
    sweeps = (Sweep("fig05", "eps", (0.005, 0.05), "covertness tolerance ε", True),
              Sweep("fig06", "T", (30.0, 100.0), "flight period T (s)"),
              Sweep("fig07", "P_J_max", (0.5, 2.0), "jamming power bound P̂ (W)", True),
              Sweep("fig08", "r_j", (5.0, 30.0), "estimation error radius r_j = r_W = r_E (m)"))
    out = tmp_path / "paper"
    summary = reproduce_paper(out, workers=2, overrides=["N1=5", "N2=5"], progress=False, sweeps=sweeps,
                              convergence_T=(50.0, 100.0), echo=lambda s: None, command_line="pytest paper")
    assert summary["failures"] == []
    expected = {"fig02_convergence.png", "fig03_trajectory_power_T.png", "fig04_trajectory_power_schemes.png",
                "fig04c_relay_power_schemes.png", "fig05_phi_vs_eps.png", "fig06_phi_vs_T.png",
                "fig07_phi_vs_P_J_max.png", "fig08_phi_vs_r_j.png"}
    assert set(summary["figures"]) == expected
    for name in expected:
        assert mpimg.imread(out / name).shape[0] > 100
    for name in ("fig02_convergence", "fig03_trajectory_power_T", "fig05_phi_vs_eps", "fig08_phi_vs_r_j"):
        assert (out / "data" / f"{name}.csv").read_text().count("\n") > 3
    claims = json.loads((out / "claims.json").read_text())["claims"]
    statuses = {c["status"] for c in claims}
    assert statuses <= {"reproduced", "not reproduced", "not evaluated", "not reproducible as stated"}
    assert all(c["numbers"] for c in claims)
    readme = (out / "README.md").read_text()
    assert "pytest paper" in readme and "observation frequencies" in readme and "Consistency checks" in readme
    assert {c["status"] for c in json.loads((out / "claims.json").read_text())["consistency"]} <= {"holds", "violated"}
    for name in expected:
        assert f"]({name})" in readme
    paper = json.loads((out / "paper.json").read_text())
    # points: T=50, the default (also T=100), eps x 2, T=30, P_J_max x 2, r_j x 2
    assert paper["solves"] == len(paper["results"]) == 3 * 9
    assert {r["rate_bottleneck"] for r in paper["results"]} <= {"phase 1", "phase 2"}
