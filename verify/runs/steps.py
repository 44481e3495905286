"""The verification steps of a run that live in linksim: the Monte-Carlo check and the flight.

``linksim.montecarlo.check_plan(plan_doc, settings) -> dict`` and
``linksim.flight.session.fly_plan(plan_doc, settings) -> dict`` (``docs/interfaces.md``). A campaign's
``[montecarlo]`` and ``[flight]`` tables are their settings classes' keys; they are checked
before a campaign runs (:func:`check_step_settings`), and each run adds its seed.
"""

from __future__ import annotations

from typing import Any, Mapping

from linksim.flight.flight_settings import FlightSettings
from linksim.flight.session import fly_plan
from linksim.montecarlo import CheckSettings, check_plan
from foundation.validation import build_settings
from foundation.verdicts import Verdict
from verify.campaign.model import Campaign, CampaignError

VERDICTS = tuple(v.value for v in Verdict)
CHECK_KEYS = ("id", "requirement", "verdict", "worst_slot", "margin", "message")


def montecarlo_settings(settings: Mapping[str, Any], seed: int = 0) -> CheckSettings:
    """``[montecarlo]`` settings of one run, with its seed (raises ValueError with one line naming
    the key)."""
    return build_settings(CheckSettings, {"seed": seed, **settings})


def flight_settings(settings: Mapping[str, Any], seed: int = 0) -> FlightSettings:
    """``[flight]`` settings of one run, as :func:`montecarlo_settings`."""
    return build_settings(FlightSettings, {"seed": seed, **settings})


def check_step_settings(campaign: Campaign) -> None:
    """Raise :class:`CampaignError` (one line naming the file and the table) if the campaign's
    ``[montecarlo]``, ``[flight]`` or a variant's ``flight`` settings are not valid settings of
    the Monte-Carlo check and the flight."""
    tables = [("[montecarlo]", campaign.montecarlo, montecarlo_settings),
              ("[flight]", campaign.flight, flight_settings)]
    tables += [(f"[[variants]] '{v.name}' flight:", v.flight, flight_settings) for v in campaign.variants]
    for where, settings, build in tables:
        try:
            if settings is not None:
                build(settings)
        except ValueError as err:
            raise CampaignError(f"{campaign.source}: {where} {err}") from None


#: Each step: its settings builder, the function it runs, and that function's name in errors.
STEPS = {"montecarlo": (montecarlo_settings, check_plan, "linksim.montecarlo.check_plan"),
         "flight": (flight_settings, fly_plan, "linksim.flight.session.fly_plan")}


def run_step(what: str, plan_doc: dict, settings: Mapping[str, Any], seed: int) -> dict:
    """The Monte-Carlo check (``what`` = "montecarlo") or the mock flight ("flight") of a plan
    document with one run's settings and seed (:data:`STEPS`)."""
    build, produce, producer = STEPS[what]
    try:
        checked = build(settings, seed)
    except ValueError as err:
        raise ValueError(f"[{what}] settings: {err}") from None
    doc = produce(plan_doc, checked)
    problem = result_problem(doc)
    if problem:
        raise ValueError(f"{what}: {producer}() returned a malformed result: {problem}")
    return doc


def result_problem(doc: Any) -> str | None:
    """What makes ``doc`` not a result document of the interface contract, or None."""
    if not isinstance(doc, dict):
        return f"expected a JSON object, got {type(doc).__name__}"
    checks = doc.get("checks")
    if not isinstance(checks, list):
        return "no 'checks' list"
    for i, check in enumerate(checks):
        if not isinstance(check, dict):
            return f"checks[{i}] is not an object"
        missing = [k for k in CHECK_KEYS if k not in check]
        if missing:
            return f"checks[{i}] lacks {', '.join(missing)}"
        if check["verdict"] not in VERDICTS:
            return f"checks[{i}] verdict {check['verdict']!r} not in {VERDICTS}"
    if doc.get("overall") not in VERDICTS:
        return f"'overall' is {doc.get('overall')!r}, expected one of {VERDICTS}"
    return None
