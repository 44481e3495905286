"""Parsing campaign files: TOML to a :class:`~verify.campaign.model.Campaign`, with one-line errors.

The keys are README.md's "Campaign file"; ``verify/campaign/default.toml`` is a commented
example (``python -m verify default-campaign``). Problems a file can have on its own -- unknown
keys, wrong types, a value out of its range, unequal zipped lists -- stop the campaign before
anything runs, with one line naming the file and the key. Reading a file needs neither the
Monte-Carlo nor the flight package: their settings tables are checked against their settings
classes when the campaign is about to run (:func:`verify.runs.steps.check_step_settings`). A
*combination* of valid values that makes a scenario inconsistent (e.g. a warden radius swept
past the S-W distance) is not known until the point is built: that run is recorded as failed
with the scenario's one-line error and the others proceed.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping

from pydantic import ValidationError

from foundation.io import read_text_file
from foundation.strict_parsing import loads_toml
from foundation.validation import build_settings
from planner.solvers.options import SCHEMES
from planner.scenario import DB_ALIASES, SCENARIO_KEYS, Scenario, ScenarioError, scenario_from_mapping
from verify.campaign.model import MAX_RUNS, Campaign, CampaignError, PlannerSettings, Variant

TOP_LEVEL_KEYS = ("name", "description", "schemes", "seeds", "scenario", "planner", "sweep",
                  "montecarlo", "flight", "variants")
VARIANT_KEYS = ("name", "schemes", "scenario", "certify", "flight_ready", "flight")
SWEEP_KINDS = ("grid", "zip")
#: Keys of ``[flight]`` that verify itself understands; the rest are the flight's settings.
FLIGHT_KEYS = ("enabled", "schemes")
#: Longest campaign name, bytes (the output directory adds "-YYYYmmdd-HHMMSS" to it).
MAX_NAME_BYTES = 200


def _kind(value: Any) -> str:
    return {dict: "a table", list: "a list", str: "a string", bool: "a boolean",
            int: "an integer", float: "a number"}.get(type(value), type(value).__name__)


def _check_scenario(values: Mapping[str, Any], where: str) -> None:
    """Raise :class:`CampaignError` (the scenario's one line, ``where`` first) unless ``values``
    make a scenario."""
    try:
        scenario_from_mapping(values, where)
    except ScenarioError as err:
        raise CampaignError(str(err)) from None


def _as_lists(table: Mapping[str, Any]) -> dict[str, Any]:
    """``table`` with tuple values as lists, as a TOML file gives them."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in table.items()}


def _step_settings(source: str, where: str, table: Mapping[str, Any], own_keys: tuple[str, ...]) -> dict:
    """A step's settings table without verify's own keys; a seed is refused (runs take theirs)."""
    settings = {k: v for k, v in table.items() if k not in own_keys}
    if "seed" in settings:
        raise CampaignError(f"{source}: {where} seed: each run's seed comes from the campaign's "
                            f"top-level 'seeds' list; remove it here")
    return settings


def _prepared(values: Mapping[str, Any]) -> dict[str, Any]:
    """Scenario keyword arguments as ``scenario_from_mapping`` prepares them (dB resolved)."""
    out = {}
    for key, value in values.items():
        if key in DB_ALIASES and isinstance(value, (int, float)) and not isinstance(value, bool):
            out[DB_ALIASES[key]] = 10.0 ** (value / 10.0)
        else:
            out[key] = tuple(value) if isinstance(value, list) else value
    return out


def _field_error(values: Mapping[str, Any]) -> bool:
    """True if validating ``values`` fails on a single key (type, range, unknown key).

    False if it passes or fails only in a cross-key check (pydantic reports those with an empty
    location): such a combination is a run failure, not a campaign-file error.
    """
    try:
        Scenario.model_validate(_prepared(values))
    except ValidationError as err:
        return any(e.get("loc") for e in err.errors())
    except (TypeError, OverflowError):
        return True
    return False


def _check_scenario_value(source: str, where: str, base: Mapping[str, Any], key: str, value: Any) -> None:
    if key not in SCENARIO_KEYS and key not in DB_ALIASES:
        raise CampaignError(f"{source}: {where}: unknown scenario key '{key}' "
                            f"(known keys: {', '.join(SCENARIO_KEYS)})")
    if isinstance(value, (dict, bool)) or value is None:
        raise CampaignError(f"{source}: {where}: key '{key}': expected a number, a point [x, y] or a "
                            f"string, got {_kind(value)}")
    values = {k: v for k, v in base.items() if not (k in DB_ALIASES and DB_ALIASES[k] == key)
              and not (key in DB_ALIASES and k == DB_ALIASES[key])}
    values[key] = value
    if _field_error(values):
        _check_scenario(values, f"{source}: {where}")


def _expect(source: str, where: str, value: Any, kind: type, what: str) -> Any:
    if isinstance(value, bool) and kind is not bool:
        raise CampaignError(f"{source}: {where}: expected {what}, got {_kind(value)}")
    if not isinstance(value, kind):
        raise CampaignError(f"{source}: {where}: expected {what}, got {_kind(value)} {value!r}")
    return value


def _unknown(source: str, where: str, table: Mapping, known) -> None:
    for key in table:
        if key not in known:
            raise CampaignError(f"{source}: {where}: unknown key '{key}' (known keys: {', '.join(known)})")


def _enabled(source: str, where: str, table: Mapping) -> bool:
    return _expect(source, f"{where} enabled", table.get("enabled", True), bool, "true or false")


# ---------------------------------------------------------------------------------- parsing

def _parse_planner(source: str, table: Any) -> PlannerSettings:
    _expect(source, "[planner]", table, dict, "a table")
    try:
        return build_settings(PlannerSettings, table)
    except ValueError as err:
        raise CampaignError(f"{source}: [planner] {err}") from None


def _parse_schemes(source: str, where: str, value: Any) -> tuple[str, ...]:
    _expect(source, where, value, list, "a list of schemes")
    if not value:
        raise CampaignError(f"{source}: {where}: must name at least one scheme")
    for scheme in value:
        if scheme not in SCHEMES:
            raise CampaignError(f"{source}: {where}: unknown scheme {scheme!r} "
                                f"(known: {', '.join(SCHEMES)})")
    if len(set(value)) != len(value):
        raise CampaignError(f"{source}: {where}: a scheme is listed twice")
    return tuple(value)


def _parse_seeds(source: str, value: Any) -> tuple[int, ...]:
    _expect(source, "seeds", value, list, "a list of integers")
    if not value:
        raise CampaignError(f"{source}: seeds: must list at least one seed")
    for seed in value:
        _expect(source, "seeds", seed, int, "integers")
        if not 0 <= seed < 2**63:
            raise CampaignError(f"{source}: seeds: {seed} is not in [0, 2^63)")
    if len(set(value)) != len(value):
        raise CampaignError(f"{source}: seeds: a seed is listed twice")
    return tuple(value)


def _parse_sweep(source: str, table: Any, base: Mapping[str, Any]) -> tuple[dict, dict]:
    _expect(source, "[sweep]", table, dict, "a table with 'grid' and/or 'zip'")
    _unknown(source, "[sweep]", table, SWEEP_KINDS)
    out = {}
    for kind in SWEEP_KINDS:
        sub = table.get(kind, {})
        where = f"[sweep.{kind}]"
        _expect(source, where, sub, dict, "a table of key = [values]")
        for key, values in sub.items():
            _expect(source, f"{where} {key}", values, list, "a list of values")
            if not values:
                raise CampaignError(f"{source}: {where} {key}: the list of values is empty")
            for value in values:
                _check_scenario_value(source, f"{where} {key}", base, key, value)
            if len({json.dumps(v) for v in values}) != len(values):
                raise CampaignError(f"{source}: {where} {key}: a value is listed twice")
        out[kind] = {k: list(v) for k, v in sub.items()}
    grid, zipped = out["grid"], out["zip"]
    both = set(grid) & set(zipped)
    if both:
        raise CampaignError(f"{source}: [sweep]: key '{sorted(both)[0]}' is in both grid and zip")
    lengths = {key: len(v) for key, v in zipped.items()}
    if len(set(lengths.values())) > 1:
        detail = ", ".join(f"{k} has {n}" for k, n in lengths.items())
        raise CampaignError(f"{source}: [sweep.zip]: zipped lists must have equal lengths ({detail})")
    for key in list(grid) + list(zipped):
        alias_clash = [k for k, lin in DB_ALIASES.items() if (k == key and lin in grid | zipped)
                       or (lin == key and k in grid | zipped)]
        if alias_clash:
            raise CampaignError(f"{source}: [sweep]: '{key}' and '{alias_clash[0]}' set the same key")
    return grid, zipped


def _parse_montecarlo(source: str, table: Any) -> dict[str, Any] | None:
    _expect(source, "[montecarlo]", table, dict, "a table")
    if not _enabled(source, "[montecarlo]", table):
        return None
    # its keys are the Monte-Carlo check's: verify.runs.steps.check_step_settings
    return _step_settings(source, "[montecarlo]", table, ("enabled",))


def _parse_flight(source: str, table: Any, schemes: tuple[str, ...]) -> tuple[dict | None, tuple]:
    _expect(source, "[flight]", table, dict, "a table")
    if not _enabled(source, "[flight]", table):
        return None, ()
    if table.get("schemes") == []:  # only the variants that ask for a flight are flown
        flown: tuple[str, ...] = ()
    else:
        flown = _parse_schemes(source, "[flight] schemes", table["schemes"]) if "schemes" in table else schemes
    for scheme in flown:
        if scheme not in schemes:
            raise CampaignError(f"{source}: [flight] schemes: {scheme!r} is not among the campaign's "
                                f"schemes ({', '.join(schemes)})")
    return _step_settings(source, "[flight]", table, FLIGHT_KEYS), flown


def _parse_flight_ready(source: str, where: str, table: Mapping[str, Any]) -> dict[str, Any] | None:
    """A variant's ``flight_ready``: true (calm air) or a table {gust = S}; None when absent or false."""
    value = table.get("flight_ready", False)
    if value is False:
        return None
    if value is True:
        value = {}
    _expect(source, f"{where} flight_ready", value, dict, "true or a table such as {gust = 3.0}")
    _unknown(source, f"{where} flight_ready", value, ("gust",))
    gust = value.get("gust", 0.0)
    if isinstance(gust, bool) or not isinstance(gust, (int, float)):
        raise CampaignError(f"{source}: {where} flight_ready gust: must be a number of m/s, got {gust!r}")
    from planner.flight_ready import flight_recipe

    try:
        flight_recipe(float(gust))
    except ScenarioError as err:
        raise CampaignError(f"{source}: {where} flight_ready {str(err).removeprefix('--')}") from None
    return {"gust": float(gust)}


def _parse_variant_flight(source: str, where: str, table: Mapping[str, Any],
                          flight: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The [flight] settings a variant's runs are flown with: the campaign's, changed by its own."""
    if "flight" not in table:
        return None
    changes = _expect(source, f"{where} flight", table["flight"], dict, "a table of [flight] settings")
    if flight is None:
        raise CampaignError(f"{source}: {where} flight: needs the campaign's [flight] table (enabled)")
    for key in (*FLIGHT_KEYS, "seed"):
        if key in changes:
            raise CampaignError(f"{source}: {where} flight: '{key}' is not a flight setting here "
                                f"(the variant's own schemes are flown, with the campaign's seeds)")
    return _as_lists({**flight, **changes})


def _certified(source: str, where: str, table: Mapping[str, Any], montecarlo: Mapping[str, Any] | None,
               flight_ready: dict[str, Any] | None) -> bool:
    """Whether a variant's margin is certified for the campaign's check (a flight_ready one always is)."""
    if flight_ready is not None and table.get("certify") is False:
        raise CampaignError(f"{source}: {where} certify: a flight_ready variant is certified "
                            f"(planner solve --flight-ready); remove certify = false")
    if not (_expect(source, f"{where} certify", table.get("certify", False), bool, "true or false")
            or flight_ready is not None):
        return False
    if montecarlo is None:
        raise CampaignError(f"{source}: {where} certify: needs a [montecarlo] table (the check "
                            f"the margin is chosen for)")
    if "halfwidth" in montecarlo:
        raise CampaignError(f"{source}: {where} certify: give [montecarlo] trials, not halfwidth "
                            f"(the margin is chosen for a trial budget)")
    return True


def _variant_name(source: str, where: str, table: Mapping[str, Any], taken: list[Variant]) -> str:
    if "name" not in table:
        raise CampaignError(f"{source}: {where}: missing key 'name'")
    name = _expect(source, f"{where} name", table["name"], str, "a string")
    if not name or any(v.name == name for v in taken):
        raise CampaignError(f"{source}: {where} name: {name!r} is empty or used twice")
    return name


def _parse_variants(source: str, value: Any, base: Mapping[str, Any], schemes: tuple[str, ...],
                    montecarlo: Mapping[str, Any] | None,
                    flight: Mapping[str, Any] | None = None) -> tuple[Variant, ...]:
    _expect(source, "[[variants]]", value, list, "an array of tables ([[variants]])")
    out: list[Variant] = []
    for i, table in enumerate(value):
        where = f"[[variants]] #{i + 1}"
        _expect(source, where, table, dict, "a table")
        _unknown(source, where, table, VARIANT_KEYS)
        name = _variant_name(source, where, table, out)
        where = f"[[variants]] '{name}'"
        chosen = _parse_schemes(source, f"{where} schemes", table["schemes"]) if "schemes" in table else schemes
        changes = table.get("scenario", {})
        _expect(source, f"{where} scenario", changes, dict, "a table of scenario keys")
        _check_scenario({**base, **changes}, f"{source}: {where} scenario")
        flight_ready = _parse_flight_ready(source, where, table)
        certify = _certified(source, where, table, montecarlo, flight_ready)
        out.append(Variant(name=name, schemes=chosen, scenario=_as_lists(changes), certify=certify,
                           flight=_parse_variant_flight(source, where, table, flight), flight_ready=flight_ready))
    return tuple(out)


def _campaign_name(source: str, value: Any) -> str:
    """The campaign's name: it names the default output directory ``verify-runs/<name>-<time>``,
    so it must be one plain path component (it never leads out of ``verify-runs/``)."""
    name = _expect(source, "name", value, str, "a string")
    if (not name.strip() or name in (".", "..") or "/" in name or "\\" in name or "\0" in name
            or len(name.encode()) > MAX_NAME_BYTES):
        raise CampaignError(f"{source}: name: {name[:80]!r} must be a plain name of 1 to {MAX_NAME_BYTES} "
                            f"bytes without '/', '\\' or NUL (it names the output directory)")
    return name


def parse_campaign(data: Mapping[str, Any], source: str, text: str = "",
                   max_runs: int = MAX_RUNS) -> Campaign:
    """Validate a decoded campaign mapping (raises :class:`CampaignError`).

    The number of runs is computed first: a campaign above ``max_runs`` is refused before any
    run is listed (a mistyped grid can ask for millions).
    """
    _unknown(source, "(top level)", data, TOP_LEVEL_KEYS)
    name = _campaign_name(source, data.get("name", Path(source).stem))
    description = _expect(source, "description", data.get("description", ""), str, "a string")
    base = data.get("scenario", {})
    _expect(source, "[scenario]", base, dict, "a table of scenario keys")
    _check_scenario(base, f"{source}: [scenario]")
    base = _as_lists(base)
    schemes = _parse_schemes(source, "schemes", data.get("schemes", ["prop"]))
    seeds = _parse_seeds(source, data.get("seeds", [0]))
    planner = _parse_planner(source, data.get("planner", {}))
    grid, zipped = _parse_sweep(source, data.get("sweep", {}), base)
    montecarlo = _parse_montecarlo(source, data["montecarlo"]) if "montecarlo" in data else None
    flight, flown = _parse_flight(source, data["flight"], schemes) if "flight" in data else (None, ())
    variants = (_parse_variants(source, data["variants"], base, schemes, montecarlo, flight)
                if "variants" in data else ())
    campaign = Campaign(name=name, description=description, source=source, text=text,
                        base_scenario=base, grid=grid, zipped=zipped, schemes=schemes, seeds=seeds,
                        planner=planner, montecarlo=montecarlo, flight=flight, flight_schemes=flown,
                        variants=variants)
    if campaign.run_count > max_runs:
        raise CampaignError(f"{source}: the campaign asks for {campaign.run_count:,} runs, more than the "
                            f"limit of {max_runs:,} (raise it with --max-runs if that is meant)")
    campaign.check_distinct()  # duplicates are a file error
    return campaign


def load_campaign(path: str | Path | None = None, max_runs: int = MAX_RUNS) -> Campaign:
    """Read and validate a campaign file; ``None`` gives the embedded default campaign."""
    if path is None:
        text = default_campaign_text()
        source = "<embedded default campaign>"
    else:
        source = str(path)
        text = read_text_file(path, CampaignError, "campaign file")
    if not text.strip():
        raise CampaignError(f"{source}: the campaign file is empty (start from `python -m verify "
                            f"default-campaign`)")
    return campaign_from_text(text, source, max_runs)


def campaign_from_text(text: str, source: str, max_runs: int = MAX_RUNS) -> Campaign:
    """Parse and validate campaign TOML text (``source`` names it in errors)."""
    return parse_campaign(loads_toml(text, source, CampaignError), source, text, max_runs)


def default_campaign_text() -> str:
    """The embedded default campaign (``verify/campaign/default.toml``)."""
    return (Path(__file__).parent / "default.toml").read_text()
