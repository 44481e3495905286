"""Run identity: the config hashes that name a campaign and each of its runs.

A run is identified by what it means -- its resolved scenario, scheme, seed, planner and check
settings -- not by how the file spells it, so that ``--resume`` finds the runs a store holds.
These hashes are part of the store format: every function here must keep giving the same
hash for the same campaign (stores made before must resume).
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING, Any, Mapping

from planner.scenario import ScenarioError, scenario_from_mapping

if TYPE_CHECKING:
    from verify.campaign.model import Campaign

#: Format of the run records and of the config hash; bump when either changes meaning.
RUN_FORMAT_VERSION = "1"


def config_hash(obj: Any) -> str:
    """SHA-256 (hex) of the key-sorted JSON of ``obj`` (tuples as lists; 1 and 1.0 differ)."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def scenario_identity(scenario: Mapping[str, Any]) -> Any:
    """What identifies a run's scenario: its resolved keys (dB spellings and int/float alike),
    or, for an inconsistent combination, the mapping as written."""
    try:
        return scenario_from_mapping(scenario, "").to_dict()
    except ScenarioError:
        return {"unresolved": scenario}


def run_id(scenario: Any, scheme: str, seed: int, planner: Mapping[str, Any],
           montecarlo: Mapping[str, Any] | None, flight: Mapping[str, Any] | None,
           certify: Mapping[str, Any] | None, flight_ready: Mapping[str, Any] | None) -> str:
    """Config hash of one run; ``scenario`` is :func:`scenario_identity`'s result."""
    identity = {"scenario": scenario, "scheme": scheme, "seed": seed, "planner": planner,
                "montecarlo": montecarlo, "flight": flight, "format": RUN_FORMAT_VERSION}
    if certify is not None:  # runs without a certified margin keep their ids
        identity["certify"] = certify
    if flight_ready is not None:
        identity["flight_ready"] = flight_ready
    return config_hash(identity)


def campaign_hash(campaign: "Campaign") -> str:
    """SHA-256 of the campaign's meaning (not its formatting): what ``--resume`` must match."""
    identity = {"base": campaign.base_scenario, "grid": campaign.grid, "zip": campaign.zipped,
                "schemes": campaign.schemes, "seeds": campaign.seeds, "planner": campaign.planner.model_dump(),
                "montecarlo": campaign.montecarlo, "flight": campaign.flight,
                "flight_schemes": campaign.flight_schemes, "format": RUN_FORMAT_VERSION}
    if campaign.variants:  # campaigns without variants keep their hash
        identity["variants"] = [variant.as_dict(campaign.certify_budget) for variant in campaign.variants]
    return config_hash(identity)


def certify_budget(montecarlo: Mapping[str, Any]) -> dict[str, Any]:
    """The check a certified variant's margin is chosen for: ``{"trials", "confidence", "looks"}``.

    ``[montecarlo]``'s trial budget (the check's default when it gives none), its confidence
    and the number of looks of its (sequential) test, as ``linksim.montecarlo`` has them.
    Imported here, where a run's identity is first needed, so that reading a campaign file
    loads no Monte-Carlo code.
    """
    from foundation.validation import build_settings
    from linksim.montecarlo import CheckSettings
    from linksim.montecarlo.trials import TrialPlan, look_schedule
    from linksim.montecarlo.check_settings import DEFAULT_TRIALS

    settings = build_settings(CheckSettings, montecarlo)
    trials = settings.trials or DEFAULT_TRIALS
    budget = TrialPlan(warden=trials, rate_R1=trials, rate_R2=trials, rule="budget")
    return {"trials": trials, "confidence": settings.confidence,
            "looks": len(look_schedule(budget, settings.sequential))}
