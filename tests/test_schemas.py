"""The schema check: the compiled validator's verdict is the reference's on valid documents and
on mutations of them, and every violation is worded by the reference (docs/interfaces.md)."""

from __future__ import annotations

import copy
import json

import jsonschema
import numpy as np
import pytest

from montecarlo_fixtures import small_plan_doc  # noqa: F401  (session fixture)

from foundation import schemas
from foundation.schemas import Schema
from foundation.strict_parsing import key_path
from linksim.montecarlo import check_plan, make_settings

PLAN, CHECK = Schema("planner", "plan"), Schema("linksim", "check")
_DELETE = object()


def _reference_errors(schema: Schema, doc) -> list[str]:
    validator = jsonschema.Draft202012Validator(schema.document())
    errors = sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path))
    return [f"{key_path(e.absolute_path)}: {e.message}" for e in errors]


def _mutations(doc: dict):
    """Documents one change away from ``doc``: each top-level key and each key of its first-level
    objects deleted, set to a string, to a negative number and to null."""
    for path in [(k,) for k in doc] + [(k, j) for k, v in doc.items() if isinstance(v, dict) for j in v]:
        for value in (None, "text", -1.5, _DELETE):
            mutated = copy.deepcopy(doc)
            parent = mutated if len(path) == 1 else mutated[path[0]]
            if value is _DELETE:
                del parent[path[-1]]
            else:
                parent[path[-1]] = value
            yield "/".join(path), mutated


@pytest.fixture(scope="module")
def small_check_doc(small_plan_doc):  # noqa: F811
    return json.loads(json.dumps(check_plan(small_plan_doc, make_settings(trials=1_000, wardens=("paper",)))))


@pytest.mark.parametrize("schema, fixture", [(PLAN, "small_plan_doc"), (CHECK, "small_check_doc")])
def test_fast_verdict_is_the_references_on_documents_and_their_mutations(schema, fixture, request):
    doc = json.loads(json.dumps(request.getfixturevalue(fixture)))
    assert schema.violations(doc) == [] == _reference_errors(schema, doc)
    rejected = 0
    for where, mutated in _mutations(doc):
        reference = _reference_errors(schema, mutated)
        assert schemas._passes_fast_check(schema, mutated) == (not reference), where
        assert schema.violations(mutated) == reference, where
        rejected += bool(reference)
    # negative control: the mutations include many invalid documents, each caught
    assert rejected > 20


def test_values_the_compiled_validator_cannot_read_go_to_the_reference(small_plan_doc):  # noqa: F811
    doc = json.loads(json.dumps(small_plan_doc))
    doc["scenario"]["N1"] = np.int64(doc["scenario"]["N1"])  # not JSON data: the reference rejects it
    assert not schemas._passes_fast_check(PLAN, doc)
    assert PLAN.violations(doc) == _reference_errors(PLAN, doc) != []
    with pytest.raises(ValueError, match=r"^plan\.json: schema violation at 'scenario/N1': "):
        PLAN.validate(doc, "plan.json")
