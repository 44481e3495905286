"""The price of flight-readiness: φ against the relay position error r_R and against the wind."""

from __future__ import annotations

import json

import pytest

from planner.scenario import DEFAULT
from verify.flight_price import _monotone_in_relay_error, price_of_flight_readiness, wind_vector


def test_wind_directions_are_against_and_across_the_transit():
    assert wind_vector(DEFAULT, "head", 6.0) == (-6.0, 0.0)  # q_I -> q_F points east
    assert wind_vector(DEFAULT, "cross", 6.0) == (0.0, 6.0)


def test_flight_price_writes_monotone_relay_error_curves_and_the_cost_of_ignoring_wind(tmp_path):
    out = tmp_path / "flight"
    summary = price_of_flight_readiness(out, workers=1, overrides=["N1=10", "N2=10"], progress=False,
                                        echo=lambda s: None, relay_errors=(0.0, 5.0), wind_speeds=(0.0, 6.0),
                                        schemes=("ben2",))
    assert summary["solves"] == 4 and not summary["failures"]
    rows = {(r["axis"], r["value"]): r for r in summary["rows"]}
    assert rows[("r_R", 5.0)]["cse"] < rows[("r_R", 0.0)]["cse"]
    assert summary["relay_error_rises"] == {"ben2": []}
    for direction in ("head", "cross"):
        row = rows[(direction, 6.0)]
        # the wind-aware plan is at least as good in its wind as the still-air plan flown there
        assert row["still_air_plan_cse"] is not None and row["cse"] >= row["still_air_plan_cse"] - 0.01
    assert (out / "flight.png").stat().st_size > 10_000
    assert "| Ben2 | head | 6 m/s |" in (out / "README.md").read_text()
    assert json.loads((out / "flight.json").read_text())["format"] == "covert-relay-flight-price"


def test_a_rise_along_the_relay_error_is_reported():
    """Negative control of the monotonicity statement: a curve that rises is named."""
    rows = [{"scheme": "prop", "axis": "r_R", "value": v, "cse": c} for v, c in ((0.0, 10.0), (1.0, 10.5), (2.0, 9.0))]
    assert _monotone_in_relay_error(rows, 0.01) == {"prop": [pytest.approx(0.5)]}
