"""The relay's own position error r_R in the Monte-Carlo verifier (docs/model.md §10): the
relay drawn and searched in its disk jointly with the warden and the eavesdropper, and nothing
changed when r_R = 0."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from montecarlo_fixtures import small_plan_doc  # noqa: F401  (session fixture)

from planner.plan import plan_hash
from linksim.montecarlo import check_plan, make_settings

PIN = Path(__file__).resolve().parent / "data" / "check_small_ben2_r_R0.json"

#: The check whose document (without ``software``) is pinned in PIN: every campaign kind
#: (worst and disk placements, importance sampling, finite and noise-uncertain wardens, both
#: rate campaigns), two seeding blocks.
PIN_SETTINGS = dict(trials=70_000, seed=5, wardens=("paper", "instantaneous", "finite", "noise-uncertainty"),
                    finite_samples=(1, 10), outage_max=0.05)


def _differences(expected, actual, path=""):
    """Paths at which two JSON values differ (floats compared exactly)."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        keys = sorted(set(expected) | set(actual))
        return [d for k in keys for d in _differences(expected.get(k), actual.get(k), f"{path}/{k}")]
    if isinstance(expected, list) and isinstance(actual, list) and len(expected) == len(actual):
        return [d for i, (e, a) in enumerate(zip(expected, actual)) for d in _differences(e, a, f"{path}/{i}")]
    return [] if expected == actual and type(expected) is type(actual) else [f"{path}: {expected!r} -> {actual!r}"]


def test_without_relay_error_every_number_is_as_pinned(small_plan_doc):
    """r_R = 0: the check document is identical to the last digit to the one recorded before the
    relay disk existed (same random streams, same searches)."""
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
