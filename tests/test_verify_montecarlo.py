"""Campaigns with the Monte-Carlo check (linksim.montecarlo) as a step of every run."""

from __future__ import annotations

import json

import pytest

from verify.campaign.parsing import load_campaign
from verify.runs.runner import RunnerOptions, run_campaign

from verify_fixtures import comparable, small_campaign, store_rows, write_campaign

MC_CAMPAIGN = small_campaign("mc", ("ben2", "prop"), 11, 5,
                             '[montecarlo]\nwardens = ["paper", "instantaneous"]\ntrials = 20000\n')


def _run(tmp_path, name):
    campaign = load_campaign(write_campaign(tmp_path, MC_CAMPAIGN, f"{name}.toml"))
    return run_campaign(campaign, RunnerOptions(output_dir=tmp_path / name, progress=False, workers=2,
                                                command_line="pytest"), echo=lambda s: None)


@pytest.mark.timeout(180)
def test_montecarlo_checks_in_every_run_and_reproducible(tmp_path):
    _run(tmp_path, "a")
    _run(tmp_path, "b")
    a, b = store_rows(tmp_path / "a"), store_rows(tmp_path / "b")
    assert all(r["status"] == "done" for r in a), [r["error"] for r in a]
    for row in a:
        mc = row["montecarlo"]
        assert mc["format"] == "covert-relay-check" and mc["seed"] == 11
        assert mc["plan"]["hash"] == row["plan_hash"]  # the check is of this run's plan
        keys = set(row["verdicts"])
        assert {"montecarlo:covertness[paper]", "montecarlo:covertness[instantaneous]", "montecarlo:rate_R1",
                "montecarlo:rate_R2"} <= keys
    assert [comparable(r) for r in a] == [comparable(r) for r in b]  # same seeds: same numbers
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    rows = {r["row"] for r in report["verdict_table"]}
    assert "montecarlo:covertness[instantaneous]" in rows
    html = (tmp_path / "a" / "report.html").read_text()
    assert "Monte Carlo" in html


