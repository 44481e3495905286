"""Campaign files: a base scenario, sweeps, schemes, checks, flights and seeds, validated up front.

A campaign file is TOML::

    name = "eps-sweep"
    schemes = ["prop", "ben2"]
    seeds = [1, 2]

    [scenario]            # base scenario: any planner scenario key (defaults: the paper's Table 2)
    N1 = 20
    N2 = 20

    [planner]             # how each point is solved
    power_method = "closed-form"
    max_iterations = 60

    [sweep.grid]          # Cartesian product over these keys
    eps = [0.005, 0.01]

    [sweep.zip]           # these lists advance together (equal lengths)
    r_W = [5, 15]
    r_E = [5, 15]

    [montecarlo]          # optional Monte-Carlo check of every run (linksim.montecarlo)
    wardens = ["paper", "instantaneous"]
    trials = 20000        # or halfwidth = 0.002: plan the trials for this interval half-width
    confidence = 0.99

    [flight]              # optional mock flight (linksim.flight) of the runs of these schemes
    schemes = ["prop"]    # (an empty list: only the variants that ask for a flight are flown)

    [[variants]]          # optional extra runs of some schemes at every point
    name = "certified"
    schemes = ["prop"]
    certify = true        # choose covert_margin (planner --certify) at [montecarlo]'s trials/confidence
    [[variants]]
    name = "outage"
    schemes = ["prop"]
    scenario = {covert_criterion = "outage", outage_max = 0.05}
    [[variants]]
    name = "flight-ready-wind"
    schemes = ["prop"]
    certify = true
    scenario = {r_R = 5.0, wind = [2.0, 6.0]}
    flight = {wind = [6.0, 2.0], gust = 3.0}  # flown: [flight]'s settings with these changes

Runs are the product (grid points x zipped rows) x schemes x seeds, then the same points x each
variant's schemes x seeds. Problems a file can have on
its own -- unknown keys, wrong types, a value out of its range, unequal zipped lists -- stop the
campaign before anything runs, with one line naming the file and the key. A *combination* of
valid values that makes a scenario inconsistent (e.g. a warden radius swept past the S-W
distance) is not known until the point is built: that run is recorded as failed with the
scenario's one-line error and the others proceed.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from foundation.io import read_text_file
from foundation.strict_parsing import loads_toml
from planner.plan import SCHEMES
from planner.scenario import DB_ALIASES, SCENARIO_KEYS, Scenario, ScenarioError, scenario_from_mapping
from foundation.validation import build_settings
from verify import linksim_steps

#: Format of the run records and of the config hash; bump when either changes meaning.
RUN_FORMAT_VERSION = "1"

TOP_LEVEL_KEYS = ("name", "description", "schemes", "seeds", "scenario", "planner", "sweep",
                  "montecarlo", "flight", "variants")
VARIANT_KEYS = ("name", "schemes", "scenario", "certify", "flight_ready", "flight")
POWER_METHODS = ("closed-form", "sca")
SWEEP_KINDS = ("grid", "zip")
#: Keys of ``[montecarlo]`` that verify itself understands; the rest go to linksim's settings.
MONTECARLO_KEYS = ("enabled", "wardens", "trials", "halfwidth", "confidence")
FLIGHT_KEYS = ("enabled", "schemes")


#: Most runs a campaign may ask for unless the user raises the limit (``--max-runs``).
MAX_RUNS = 10_000
#: Longest campaign name, bytes (the output directory adds "-YYYYmmdd-HHMMSS" to it).
MAX_NAME_BYTES = 200


class CampaignError(ValueError):
    """A campaign file is invalid. ``str(err)`` is one line naming the file and the key."""


class PlannerSettings(BaseModel):
    """How every point of a campaign is solved (``planner.solvers.schemes.solve`` arguments)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    power_method: str = "closed-form"
    max_iterations: int = 60
    ben1_alpha: float = 0.5

    @model_validator(mode="after")
    def _in_range(self) -> "PlannerSettings":
        problem = None
        if self.power_method not in POWER_METHODS:
            problem = f"power_method: must be one of {', '.join(POWER_METHODS)}, got {self.power_method!r}"
        elif self.max_iterations < 1:
            problem = f"max_iterations: must be >= 1, got {self.max_iterations}"
        elif not 0 < self.ben1_alpha < 1:
            problem = f"ben1_alpha: must lie in (0, 1), got {self.ben1_alpha!r}"
        if problem:
            raise ValueError(problem)
        return self

    def as_dict(self) -> dict[str, Any]:
        return self.model_dump()


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: a scenario point, a scheme and a seed, with what to check.

    ``scenario`` is the raw mapping (base scenario plus this point's swept values); it is
    validated by the run itself, so an inconsistent combination becomes a recorded failure.
    """

    run_id: str  # config hash: SHA-256 of the canonical JSON of everything that defines the run
    index: int
    point: dict[str, Any]  # the swept keys and their values at this point
    scenario: dict[str, Any]
    scheme: str
    seed: int
    planner: dict[str, Any]
    montecarlo: dict[str, Any] | None = None
    flight: dict[str, Any] | None = None
    variant: str | None = None  # name of the campaign variant this run belongs to (None: the main product)
    certify: dict[str, Any] | None = None  # {"trials", "confidence"}: choose covert_margin for that check
    flight_ready: dict[str, Any] | None = None  # {"gust"}: planner solve --flight-ready's scenario changes
    # a feasible design (alpha, waypoints, P_S, P_R) added to the planner's starts, e.g. the
    # neighbouring sweep point's plan
    warm_start: dict[str, Any] | None = None

    @property
    def label(self) -> str:
        """Short human-readable name: scheme (and variant), swept values and seed."""
        head = self.scheme if self.variant is None else f"{self.scheme}[{self.variant}]"
        parts = [head] + [f"{k}={_fmt(v)}" for k, v in self.point.items()] + [f"seed={self.seed}"]
        return " ".join(parts)

    def as_dict(self) -> dict[str, Any]:
        out = {"run_id": self.run_id, "index": self.index, "point": self.point,
               "scenario": self.scenario, "scheme": self.scheme, "seed": self.seed,
               "planner": self.planner, "montecarlo": self.montecarlo, "flight": self.flight,
               "variant": self.variant, "certify": self.certify, "flight_ready": self.flight_ready}
        if self.warm_start is not None:
            out["warm_start"] = self.warm_start
        return out


@dataclass(frozen=True)
class Variant:
    """Extra runs of a campaign: some schemes with scenario changes, a certified margin and/or a flight."""

    name: str
    schemes: tuple[str, ...]
    scenario: dict[str, Any]
    certify: dict[str, Any] | None  # {"trials", "confidence"} of the check the margin is chosen for
    flight: dict[str, Any] | None = None  # the [flight] settings its runs are flown with; None: not flown
    flight_ready: dict[str, Any] | None = None  # {"gust"}: planned as planner solve --flight-ready

    def as_dict(self) -> dict[str, Any]:
        out = {"name": self.name, "schemes": list(self.schemes), "scenario": self.scenario,
               "certify": self.certify}
        for key in ("flight", "flight_ready"):  # variants without them keep their campaign's hash
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        return out


@dataclass(frozen=True)
class Campaign:
    """A validated campaign: everything needed to enumerate and run its points."""

    name: str
    description: str
    source: str  # file path or "<embedded default>"
    text: str  # the campaign file as written (for provenance)
    base_scenario: dict[str, Any]
    grid: dict[str, list]
    zipped: dict[str, list]
    schemes: tuple[str, ...]
    seeds: tuple[int, ...]
    planner: PlannerSettings
    montecarlo: dict[str, Any] | None
    flight: dict[str, Any] | None
    flight_schemes: tuple[str, ...] = field(default=())
    variants: tuple[Variant, ...] = field(default=())

    @property
    def campaign_hash(self) -> str:
        """SHA-256 of the campaign's meaning (not its formatting): what ``--resume`` must match."""
        identity = {"base": self.base_scenario, "grid": self.grid, "zip": self.zipped,
                    "schemes": self.schemes, "seeds": self.seeds, "planner": self.planner.as_dict(),
                    "montecarlo": self.montecarlo, "flight": self.flight,
                    "flight_schemes": self.flight_schemes, "format": RUN_FORMAT_VERSION}
        if self.variants:  # campaigns without variants keep their hash
            identity["variants"] = [v.as_dict() for v in self.variants]
        return config_hash(identity)

    @property
    def run_count(self) -> int:
        """How many runs the campaign asks for (points x (schemes + each variant's schemes) x
        seeds), without listing them."""
        n_points = math.prod(len(values) for values in self.grid.values())
        if self.zipped:
            n_points *= len(next(iter(self.zipped.values())))
        schemes = len(self.schemes) + sum(len(v.schemes) for v in self.variants)
        return n_points * schemes * len(self.seeds)

    def points(self) -> list[dict[str, Any]]:
        """The swept values of every scenario point, grid product x zipped rows, in file order."""
        grid_axes = [[(key, v) for v in values] for key, values in self.grid.items()]
        zip_rows = ([list(zip(self.zipped, row)) for row in zip(*self.zipped.values())]
                    if self.zipped else [[]])
        out = []
        for combo in itertools.product(*grid_axes):
            for row in zip_rows:
                out.append(dict(list(combo) + row))
        return out

    def runs(self) -> list[RunSpec]:
        """Every run: points x schemes x seeds (raises :class:`CampaignError` on duplicates)."""
        specs: list[RunSpec] = []
        seen: dict[str, str] = {}
        groups = [(None, self.schemes, {}, None, None, None)] + [
            (v.name, v.schemes, v.scenario, v.certify, v.flight, v.flight_ready) for v in self.variants]
        for variant, schemes, changes, certify, variant_flight, flight_ready in groups:
            for point in self.points():
                scenario = {**self.base_scenario, **point, **changes}
                try:  # identify a run by what it means: resolved keys, dB spellings and int/float alike
                    resolved: Any = scenario_from_mapping(scenario, "").to_dict()
                except ScenarioError:  # an inconsistent combination: identified by what was written
                    resolved = {"unresolved": scenario}
                for scheme in schemes:
                    flight = (variant_flight if variant is not None else
                              self.flight if scheme in self.flight_schemes else None)
                    for seed in self.seeds:
                        identity = {"scenario": resolved, "scheme": scheme, "seed": seed,
                                    "planner": self.planner.as_dict(), "montecarlo": self.montecarlo,
                                    "flight": flight, "format": RUN_FORMAT_VERSION}
                        if certify is not None:  # runs without a certified margin keep their ids
                            identity["certify"] = certify
                        if flight_ready is not None:
                            identity["flight_ready"] = flight_ready
                        run_id = config_hash(identity)
                        spec = RunSpec(run_id=run_id, index=len(specs), point=dict(point), scenario=scenario,
                                       scheme=scheme, seed=seed, planner=self.planner.as_dict(),
                                       montecarlo=self.montecarlo, flight=flight, variant=variant,
                                       certify=certify, flight_ready=flight_ready)
                        if run_id in seen:
                            raise CampaignError(f"{self.source}: [sweep]: runs '{seen[run_id]}' and "
                                                f"'{spec.label}' are the same configuration (duplicate values)")
                        seen[run_id] = spec.label
                        specs.append(spec)
        return specs


# ---------------------------------------------------------------------------------- helpers

def _fmt(value: Any) -> str:
    if isinstance(value, (list, tuple)):
        return "(" + ",".join(_fmt(v) for v in value) + ")"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _canonical(value: Any) -> Any:
    """JSON-ready copy with tuples as lists and ints that are whole floats left as written."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    return value


def config_hash(obj: Any) -> str:
    text = json.dumps(_canonical(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _kind(value: Any) -> str:
    return {dict: "a table", list: "a list", str: "a string", bool: "a boolean",
            int: "an integer", float: "a number"}.get(type(value), type(value).__name__)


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
        try:
            scenario_from_mapping(values, f"{source}: {where}")
        except ScenarioError as err:
            raise CampaignError(str(err)) from None


def _expect(source: str, where: str, value: Any, kind: type | tuple, what: str) -> Any:
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        raise CampaignError(f"{source}: {where}: expected {what}, got {_kind(value)}")
    if not isinstance(value, kind):
        raise CampaignError(f"{source}: {where}: expected {what}, got {_kind(value)} {value!r}")
    return value


def _unknown(source: str, where: str, table: Mapping, known) -> None:
    for key in table:
        if key not in known:
            raise CampaignError(f"{source}: {where}: unknown key '{key}' (known keys: {', '.join(known)})")


def _enabled(source: str, where: str, table: Mapping) -> bool:
    enabled = table.get("enabled", True)
    _expect(source, f"{where} enabled", enabled, bool, "true or false")
    return enabled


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
    settings = {k: v for k, v in table.items() if k != "enabled"}
    if "seed" in settings:
        raise CampaignError(f"{source}: [montecarlo] seed: each run's seed comes from the campaign's "
                            f"top-level 'seeds' list; remove it here")
    if "wardens" in settings:
        wardens = _expect(source, "[montecarlo] wardens", settings["wardens"], list, "a list of warden models")
        if not wardens or not all(isinstance(w, str) and w for w in wardens):
            raise CampaignError(f"{source}: [montecarlo] wardens: expected a non-empty list of model names")
    if "trials" in settings:
        trials = _expect(source, "[montecarlo] trials", settings["trials"], int, "an integer")
        if trials < 1:
            raise CampaignError(f"{source}: [montecarlo] trials: must be >= 1, got {trials}")
    for key, lo, hi in (("halfwidth", 0.0, 1.0), ("confidence", 0.0, 1.0)):
        if key in settings:
            value = _expect(source, f"[montecarlo] {key}", settings[key], (int, float), "a number")
            if not lo < value < hi:
                raise CampaignError(f"{source}: [montecarlo] {key}: must lie in ({lo:g}, {hi:g}), got {value!r}")
    problem = linksim_steps.montecarlo_settings_problem(settings)
    if problem:
        raise CampaignError(f"{source}: [montecarlo] {problem}")
    return settings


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
    settings = {k: v for k, v in table.items() if k not in FLIGHT_KEYS}
    if "seed" in settings:
        raise CampaignError(f"{source}: [flight] seed: each run's seed comes from the campaign's "
                            f"top-level 'seeds' list; remove it here")
    problem = linksim_steps.flight_settings_problem(settings)
    if problem:
        raise CampaignError(f"{source}: [flight] {problem}")
    return settings, flown


def _parse_flight_ready(source: str, where: str, table: Mapping[str, Any]) -> dict[str, Any] | None:
    """A variant's ``flight_ready``: true (calm air) or a table {gust = S}; None when absent or false."""
    if "flight_ready" not in table:
        return None
    value = table["flight_ready"]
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
    settings = {**flight, **changes}
    problem = linksim_steps.flight_settings_problem(settings)
    if problem:
        raise CampaignError(f"{source}: {where} flight: {problem}")
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in settings.items()}


def _parse_variants(source: str, value: Any, base: Mapping[str, Any], schemes: tuple[str, ...],
                    montecarlo: Mapping[str, Any] | None,
                    flight: Mapping[str, Any] | None = None) -> tuple[Variant, ...]:
    _expect(source, "[[variants]]", value, list, "an array of tables ([[variants]])")
    out: list[Variant] = []
    for i, table in enumerate(value):
        where = f"[[variants]] #{i + 1}"
        _expect(source, where, table, dict, "a table")
        _unknown(source, where, table, VARIANT_KEYS)
        if "name" not in table:
            raise CampaignError(f"{source}: {where}: missing key 'name'")
        name = _expect(source, f"{where} name", table["name"], str, "a string")
        if not name or any(v.name == name for v in out):
            raise CampaignError(f"{source}: {where} name: {name!r} is empty or used twice")
        where = f"[[variants]] '{name}'"
        chosen = _parse_schemes(source, f"{where} schemes", table["schemes"]) if "schemes" in table else schemes
        changes = table.get("scenario", {})
        _expect(source, f"{where} scenario", changes, dict, "a table of scenario keys")
        try:
            scenario_from_mapping({**base, **changes}, f"{source}: {where} scenario")
        except ScenarioError as err:
            raise CampaignError(str(err)) from None
        certify = None
        flight_ready = _parse_flight_ready(source, where, table)
        if flight_ready is not None and table.get("certify") is False:
            raise CampaignError(f"{source}: {where} certify: a flight_ready variant is certified "
                                f"(planner solve --flight-ready); remove certify = false")
        if (_expect(source, f"{where} certify", table.get("certify", False), bool, "true or false")
                or flight_ready is not None):
            if montecarlo is None:
                raise CampaignError(f"{source}: {where} certify: needs a [montecarlo] table (the check "
                                    f"the margin is chosen for)")
            if "halfwidth" in montecarlo:
                raise CampaignError(f"{source}: {where} certify: give [montecarlo] trials, not halfwidth "
                                    f"(the margin is chosen for a trial budget)")
            from linksim.montecarlo.check import TrialPlan, look_schedule
            from linksim.montecarlo.settings import DEFAULT_TRIALS

            trials = int(montecarlo.get("trials", DEFAULT_TRIALS))
            budget = TrialPlan(warden=trials, rate_R1=trials, rate_R2=trials, rule="budget")
            certify = {"trials": trials, "confidence": float(montecarlo.get("confidence", 0.99)),
                       "looks": len(look_schedule(budget, bool(montecarlo.get("sequential", False))))}
        out.append(Variant(name=name, schemes=chosen,
                           scenario={k: (list(v) if isinstance(v, tuple) else v) for k, v in changes.items()},
                           certify=certify, flight=_parse_variant_flight(source, where, table, flight),
                           flight_ready=flight_ready))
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
    try:
        scenario_from_mapping(base, f"{source}: [scenario]")
    except ScenarioError as err:
        raise CampaignError(str(err)) from None
    base = {k: (list(v) if isinstance(v, tuple) else v) for k, v in base.items()}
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
    campaign.runs()  # duplicates are a file error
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
    """The embedded default campaign (``verify/campaigns/default.toml``)."""
    return (Path(__file__).parent / "campaigns" / "default.toml").read_text()
