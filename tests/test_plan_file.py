"""The plan file: schema round trip, atomic writes, clear load errors, re-checks from the file alone."""

import json

import jsonschema
import numpy as np
import pytest

from foundation.io import write_json_atomic
from planner.plan import (PLAN_SCHEMA, PlanError, claim_mismatches, load_plan, plan_from_dict,
                          plan_to_dict, read_plan_document, write_plan)


@pytest.fixture()
def plan_doc(small_prop_plan, tmp_path):
    path = write_plan(small_prop_plan, tmp_path / "plan.json")
    return json.loads(path.read_text())


def test_schema_round_trip(small_prop_plan, tmp_path):
    path = write_plan(small_prop_plan, tmp_path / "sub" / "plan.json")
    doc = json.loads(path.read_text())
    jsonschema.Draft202012Validator.check_schema(PLAN_SCHEMA.document())
    jsonschema.validate(doc, PLAN_SCHEMA.document())
    assert doc["format"] == "covert-relay-plan" and doc["version"] == "1.2"
    loaded = load_plan(path)
    again = plan_to_dict(loaded)
    for key in ("scheme", "scenario", "alpha", "waypoints", "P_S", "P_R", "metrics", "trace", "solver", "starts"):
        assert again[key] == doc[key], key
    sc = small_prop_plan.scenario
    assert len(doc["waypoints"]) == sc.N + 1 and len(doc["P_S"]) == sc.N1 and len(doc["P_R"]) == sc.N2
    claims = doc["metrics"]["claims"]
    assert len(claims["R1_sec"]) == sc.N1 and len(claims["R2_sec"]) == sc.N2
    assert min(claims["dep_lower"]) >= 1 - sc.eps - 1e-9
    assert set(doc["scenario"]) >= {"q_I", "eps", "energy_model", "P0", "A"}
    assert doc["metrics"]["energy_exact"] <= doc["metrics"]["energy_paper"]
    assert doc["metrics"]["bits_per_joule"] == pytest.approx(
        doc["metrics"]["rate_avg"] * sc.T / doc["metrics"]["energy_paper"])
    assert claim_mismatches(doc) == []


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    path = write_json_atomic({"a": 1}, tmp_path / "x.json")
    with pytest.raises(ValueError):
        write_json_atomic({"a": float("nan")}, path)  # JSON has no NaN: the write fails midway
    assert json.loads(path.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(format="something-else"), "'format' is 'something-else'"),
    (lambda d: d.update(version="9.9"), "plan version '9.9' is not supported"),
    (lambda d: d.update(alpha=1.5), "schema violation at 'alpha'"),
    (lambda d: d.pop("P_R"), "schema violation at '(top level)': 'P_R' is a required property"),
    (lambda d: d["waypoints"].pop(), "sizes do not match the scenario"),
    (lambda d: d["scenario"].update(eps=2.0), "schema violation at 'scenario/eps'"),
    (lambda d: d["scenario"].update(r_W=500.0), "r_W: warden error radius"),
    (lambda d: d["metrics"]["claims"]["R1_sec"].pop(), "claims/R1_sec has"),
])
def test_bad_plans_give_one_clear_line(plan_doc, mutate, message):
    mutate(plan_doc)
    with pytest.raises(PlanError) as err:
        plan_from_dict(plan_doc, "p.json")
    assert message in str(err.value)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("reader", [load_plan, read_plan_document])
@pytest.mark.parametrize("text, message", [(None, "no such plan file"), ("{not json", "not valid JSON"),
                                           ("[1, 2]", "must be a JSON object")])
def test_unreadable_files(tmp_path, reader, text, message):
    path = tmp_path / "plan.json"
    if text is not None:
        path.write_text(text)
    with pytest.raises(PlanError, match=message):
        reader(path)


def test_constraints_rechecked_from_the_file_alone(plan_doc):
    sc_N1 = plan_doc["scenario"]["N1"]
    assert plan_from_dict(plan_doc).violations() == []
    # each tampering breaks exactly the constraint it targets
    cases = {
        "acceleration: waypoint 4": lambda d: d["waypoints"].__setitem__(4, [d["waypoints"][4][0], d["waypoints"][4][1] + 25.0]),
        "speed": lambda d: d["waypoints"].__setitem__(3, [d["waypoints"][3][0] + 500.0, d["waypoints"][3][1]]),
        "endpoint": lambda d: d["waypoints"].__setitem__(-1, [710.0, 350.0]),
        "P_S: above its maximum": lambda d: d["P_S"].__setitem__(0, 5.0),
        "P_R: above its maximum": lambda d: d["P_R"].__setitem__(0, 5.0),
        "covert (P2b): slot 2": lambda d: d["P_S"].__setitem__(1, d["metrics"]["claims"]["covert_cap"][1] * 1.01),
    }
    for needle, tamper in cases.items():
        doc = json.loads(json.dumps(plan_doc))
        tamper(doc)
        problems = plan_from_dict(doc, allow_edited=True).violations()
        assert any(needle in str(p) for p in problems), (needle, problems)
    assert sc_N1 >= 2


def test_claim_mismatches_are_found(plan_doc):
    doc = json.loads(json.dumps(plan_doc))
    doc["metrics"]["claims"]["R2_sec"][0] *= 1.5
    doc["metrics"]["cse"] *= 2
    problems = claim_mismatches(doc)
    assert any("claims/R2_sec" in p for p in problems)
    assert any("metrics/cse" in p for p in problems)
    assert np.isfinite(plan_doc["metrics"]["cse"])
