"""The committed JSON Schemas of the documents the project writes and reads (docs/interfaces.md):
each is loaded once from its package's ``schemas/`` directory and checked with JSON Schema
draft 2020-12.

Two validators share the work: ``jsonschema_rs`` (compiled, about a hundred times faster) decides
whether a document is valid, and ``jsonschema`` (the reference implementation) finds and words
the violations of a document the first one rejects, so every message is the reference's and a
document is only ever rejected when the reference rejects it. (One reading differs: a Python tuple
passes as an array, as the JSON it is written as does.) Valid documents, every document the
project writes among them, never load the reference.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any

from foundation.strict_parsing import key_path


@dataclass(frozen=True)
class Schema:
    """The schema ``PACKAGE/schemas/NAME.schema.json`` (the package owning the document names it:
    ``Schema("planner", "plan")``)."""

    package: str
    name: str

    def document(self) -> dict:
        """The schema itself (loaded once)."""
        return _load(self)

    def violations(self, doc: Any) -> list[str]:
        """Every violation of ``doc``, one line each (``where: message``, in document order);
        empty: valid."""
        return [f"{key_path(err.absolute_path)}: {err.message}" for err in _errors(self, doc)]

    def validate(self, doc: Any, source: str, error: type[Exception] = ValueError) -> None:
        """Raise ``error`` with one line naming ``source`` and the field of the first violation
        (and how many more there are) unless ``doc`` follows the schema."""
        errors = _errors(self, doc)
        if errors:
            more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
            raise error(f"{source}: schema violation at '{key_path(errors[0].absolute_path)}': "
                        f"{errors[0].message}{more}")


@lru_cache(maxsize=None)
def _load(schema: Schema) -> dict:
    return json.loads(resources.files(schema.package).joinpath("schemas", f"{schema.name}.schema.json").read_text())


@lru_cache(maxsize=None)
def _fast_validator(schema: Schema):
    import jsonschema_rs

    return jsonschema_rs.Draft202012Validator(_load(schema), validate_formats=False)


@lru_cache(maxsize=None)
def _reference_validator(schema: Schema):
    import jsonschema

    return jsonschema.Draft202012Validator(_load(schema))


def _passes_fast_check(schema: Schema, doc: Any) -> bool:
    """True when the compiled validator accepts ``doc``; False when it rejects it or cannot read
    it (a value that is not plain JSON data, e.g. a NumPy integer): the reference then decides."""
    try:
        return _fast_validator(schema).is_valid(doc)
    except (ValueError, TypeError):
        return False


def _errors(schema: Schema, doc: Any) -> list:
    """The reference's violations of ``doc`` in document order (none without asking it when the
    compiled validator accepts ``doc``)."""
    if _passes_fast_check(schema, doc):
        return []
    return sorted(_reference_validator(schema).iter_errors(doc), key=lambda e: list(e.absolute_path))
