"""Verdicts and check entries: the one type every verifier reports in.

The planner's re-checks, the Monte-Carlo check and the flight verification each produce a list
of :class:`CheckEntry` and combine their verdicts with :func:`combine`. A check entry becomes a
dict (``{id, requirement, verdict, worst_slot, margin, message, ...}``, docs/interfaces.md) only
where a document is written.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Iterable, Mapping

from foundation.io import finite_or_none


class Verdict(StrEnum):
    """The outcome of a check. A ``str``: it compares equal to, and serializes as, its name."""

    PASS = "PASS"
    FAIL = "FAIL"
    INCONCLUSIVE = "INCONCLUSIVE"


PASS, FAIL, INCONCLUSIVE = Verdict.PASS, Verdict.FAIL, Verdict.INCONCLUSIVE
#: Severity order: the combined verdict of several checks is the most severe one.
SEVERITY = (FAIL, INCONCLUSIVE, PASS)


def combine(verdicts: Iterable[str]) -> Verdict:
    """FAIL if any check fails, else INCONCLUSIVE if any is, else PASS (also for no checks)."""
    present = {Verdict(v) for v in verdicts}
    return next((v for v in SEVERITY if v in present), PASS)


@dataclass(frozen=True)
class CheckEntry:
    """One check of a verifier: what was checked, its verdict, the worst slot and the margin.

    ``margin`` is positive when the check passes (its unit is the entry's business, named in
    ``extra`` as ``unit``); ``worst_slot`` numbers slots 1..N (None: not slot-wise). ``extra``
    holds what the entry adds to the contract's keys (warden, value, tolerance, per-slot rows).
    """

    id: str
    requirement: str
    verdict: Verdict
    worst_slot: int | None
    margin: float | None
    message: str
    extra: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "verdict", Verdict(self.verdict))
        object.__setattr__(self, "worst_slot", None if self.worst_slot is None else int(self.worst_slot))
        object.__setattr__(self, "margin", finite_or_none(self.margin))

    def as_dict(self) -> dict[str, Any]:
        """The entry as the documents store it."""
        return {"id": self.id, "requirement": self.requirement, "verdict": self.verdict,
                "worst_slot": self.worst_slot, "margin": self.margin, "message": self.message,
                **self.extra}


def check_dicts(entries: Iterable[CheckEntry]) -> list[dict[str, Any]]:
    """Check entries as the documents store them."""
    return [entry.as_dict() for entry in entries]
