"""Campaign variants (certified and outage-designed runs), sequential checks in campaigns, the
report's covertness table, and the price-of-certainty figure command."""

from __future__ import annotations

import json

import pytest

from verify.campaign.model import CampaignError
from verify.campaign.parsing import load_campaign
from verify.certainty import price_of_certainty
from verify.runs.runner import RunnerOptions, run_campaign

from verify_fixtures import run_cli, store_rows, write_campaign

BASE = """
name = "certainty"
schemes = ["ben2"]
seeds = [5]
[scenario]
N1 = 10
N2 = 10
[montecarlo]
wardens = ["paper", "instantaneous"]
trials = 262144
confidence = 0.99
sequential = true
"""

VARIANTS = """
[[variants]]
name = "certified"
certify = true
[[variants]]
name = "outage"
scenario = {covert_criterion = "outage", outage_max = 0.05, covert_margin = 0.05}
"""


def test_variants_add_runs_and_keep_the_main_run_ids(tmp_path):
    plain = load_campaign(write_campaign(tmp_path, BASE, "plain.toml")).runs()
    runs = load_campaign(write_campaign(tmp_path, BASE + VARIANTS)).runs()
    assert [r.label for r in runs] == ["ben2 seed=5", "ben2[certified] seed=5", "ben2[outage] seed=5"]
    assert runs[0].run_id == plain[0].run_id  # adding variants does not rename the main runs
    # a sequential check of 262144 trials looks at 65536, 131072 and 262144: the margin is for 3 looks
    assert runs[1].certify == {"trials": 262144, "confidence": 0.99, "looks": 3}
    assert runs[2].certify is None and runs[2].scenario["covert_criterion"] == "outage"
    assert len({r.run_id for r in runs}) == 3


@pytest.mark.parametrize("text, expected", [
    ('[[variants]]\nschemes = ["prop"]', "[[variants]] #1: missing key 'name'"),
    ('[[variants]]\nname = "a"\ncolour = 1', "unknown key 'colour'"),
    ('[[variants]]\nname = "a"\n[[variants]]\nname = "a"', "'a' is empty or used twice"),
    ('[[variants]]\nname = "a"\nscenario = {covert_margin = 1}', "key 'covert_margin': must lie in [0, 1)"),
    ('[[variants]]\nname = "a"\nscenario = {covert_criterion = "outage"}', "outage_max: required"),
    ('[[variants]]\nname = "a"\ncertify = true', "certify: needs a [montecarlo] table"),
    ('[montecarlo]\nhalfwidth = 0.01\n[[variants]]\nname = "a"\ncertify = true', "give [montecarlo] trials"),
    ('[[variants]]\nname = "a"\nschemes = ["ben3"]', "unknown scheme 'ben3'"),
    ('[[variants]]\nname = "a"\ncertify = "yes"', "certify: expected true or false"),
])
def test_bad_variants_get_one_line(tmp_path, text, expected):
    with pytest.raises(CampaignError) as err:
        load_campaign(write_campaign(tmp_path, text))
    assert expected in str(err.value) and "\n" not in str(err.value)


@pytest.mark.timeout(240)
def test_certified_and_outage_runs_decide_and_the_report_shows_trials_and_cost(tmp_path):
    campaign = load_campaign(write_campaign(tmp_path, BASE + VARIANTS))
    out = tmp_path / "out"
    run_campaign(campaign, RunnerOptions(output_dir=out, progress=False, workers=2, command_line="pytest"),
                 echo=lambda s: None)
    main, certified, outage = store_rows(out)
    assert all(r["status"] == "done" for r in (main, certified, outage)), [r["error"] for r in (main, certified, outage)]
    key = "montecarlo:covertness[paper]"
    # the plan at its bound cannot be decided within the budget: the sequential check used it all
    assert main["verdicts"][key] == "INCONCLUSIVE"
    assert main["montecarlo"]["trials"]["warden"] == 262144
    # the certified plan is decided, and says how its margin was chosen
    assert certified["verdicts"][key] == "PASS"
    cert = certified["plan"]["covertness"]
    assert cert["certify"]["trials"] == 262144 and cert["certify"]["looks"] == 3
    assert cert["design"]["covert_margin"] > 0 and cert["claim"]["eps"] == main["plan"]["scenario"]["eps"]
    assert outage["verdicts"]["montecarlo:covert_outage[instantaneous]"] == "PASS"

    report = json.loads((out / "report.json").read_text())
    runs = {r["label"]: r for r in report["runs"]}
    assert runs["ben2 seed=5"]["montecarlo_use"] == {"trials": 262144, "budget": 262144, "sequential": True,
                                                     "decided": False, "overall": main["montecarlo"]["overall"]}
    assert runs["ben2[certified] seed=5"]["covertness"]["certified"] is True
    for label in ("ben2[certified] seed=5", "ben2[outage] seed=5"):  # dep_claim included
        assert runs[label]["montecarlo_use"]["decided"] is True, label
    assert runs["ben2 seed=5"]["cse_relative"] is None
    rel = runs["ben2[certified] seed=5"]["cse_relative"]
    assert rel == pytest.approx(certified["metrics"]["cse"] / main["metrics"]["cse"] - 1)
    assert runs["ben2[outage] seed=5"]["covertness"]["criterion"] == "outage"
    md = (out / "report.md").read_text()
    assert "## Covertness design and Monte-Carlo decisions" in md
    assert "| ben2[outage] seed=5 | outage δ = 0.05 | 0.05 |" in md
    assert "262,144 (262,144, sequential) | no |" in md
    assert 'id="covertness-table"' in (out / "report.html").read_text()


@pytest.mark.timeout(120)
def test_price_of_certainty_writes_figure_data_and_readme(tmp_path):
    summary = price_of_certainty(tmp_path / "c", workers=1, overrides=("N1=5", "N2=5"), progress=False,
                                 echo=lambda s: None, margins=(0.0, 0.3), outage_levels=(0.05,),
                                 schemes=("ben2",))
    assert summary["solves"] == 3 and not summary["failures"]
    for name in ("certainty.png", "certainty.json", "README.md", "data/certainty.csv"):
        assert (tmp_path / "c" / name).stat().st_size > 0
    rows = summary["rows"]
    assert [(r["criterion"], r["covert_margin"], r["outage_max"]) for r in rows] == [
        ("mean", 0.0, None), ("mean", 0.3, None), ("outage", 0.0, 0.05)]
    assert 0 < summary["certified_margin"] < 1
    csv = (tmp_path / "c" / "data" / "certainty.csv").read_text().splitlines()
    assert csv[0].startswith("scheme,criterion,covert_margin,outage_max") and len(csv) == 4


def test_certainty_cli_bad_override_is_one_line(tmp_path):
    res = run_cli("certainty", "-o", str(tmp_path / "c"), "--set", "covert_margin=1", "--no-progress", timeout=60)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "covert_margin" in lines[0] and "Traceback" not in res.stderr
