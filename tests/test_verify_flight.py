"""Campaigns with a mock flight (linksim.flight on our mock autopilot) as a step of chosen runs."""

from __future__ import annotations

import json

import pytest

from verify.campaign.parsing import load_campaign
from verify.runs.runner import RunnerOptions, run_campaign

from mavlink_fixtures import scaled_speedup
from verify_fixtures import small_campaign, store_rows, write_campaign

FLIGHT_CAMPAIGN = small_campaign("fly", ("ben2", "ben1"), 2, 5, """[flight]
schemes = ["ben2"]
mode = "offboard"
speedup = SPEEDUP
tolerances = { position_m = 50.0, timing_s = 5.0 }
""")


@pytest.mark.timeout(300)
def test_flight_step_runs_for_the_chosen_scheme_only(tmp_path):
    # 50 times real time on an idle machine, less on a starved one (see scaled_speedup)
    text = FLIGHT_CAMPAIGN.replace("SPEEDUP", f"{scaled_speedup(50.0, 6.0):g}")
    campaign = load_campaign(write_campaign(tmp_path, text))
    run_campaign(campaign, RunnerOptions(output_dir=tmp_path / "out", progress=False, workers=2,
                                         command_line="pytest"), echo=lambda s: None)
    rows = {r["scheme"]: r for r in store_rows(tmp_path / "out")}
    assert rows["ben2"]["status"] == "done", rows["ben2"]["error"]
    flight = rows["ben2"]["flight"]
    assert flight["format"] == "covert-relay-flight"
    assert flight["settings"]["seed"] == 2 and flight["settings"]["tolerances"]["position_m"] == 50.0
    assert "flight:tracking" in rows["ben2"]["verdicts"]
    assert rows["ben1"]["flight"] is None and not any(k.startswith("flight:") for k in rows["ben1"]["verdicts"])
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    tracking = next(r for r in report["verdict_table"] if r["row"] == "flight:tracking")
    assert tracking["not_checked"] == 1 and tracking["PASS"] + tracking["FAIL"] + tracking["INCONCLUSIVE"] == 1


