"""The campaign's settings and domain types: a validated campaign, its variants and its runs.

:mod:`verify.campaign.parsing` builds a :class:`Campaign` from a TOML file; the campaign lists
its scenario points and runs (:class:`RunSpec`), each named by its config hash
(:mod:`verify.campaign.identity`).
"""

from __future__ import annotations

import itertools
import math
import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from pydantic import BaseModel, ConfigDict, model_validator

from planner.solvers.options import POWER_METHODS, SolveOptions
from verify.campaign import identity

#: Most runs a campaign may ask for unless the user raises the limit (``--max-runs``).
MAX_RUNS = 10_000


class CampaignError(ValueError):
    """A campaign file is invalid. ``str(err)`` is one line naming the file and the key."""


class PlannerSettings(BaseModel):
    """How every point of a campaign is solved (:class:`planner.solvers.options.SolveOptions` fields)."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True)

    power_method: str = SolveOptions.power_method
    max_iterations: int = SolveOptions.max_iterations
    ben1_alpha: float = SolveOptions.ben1_alpha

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
    certify: dict[str, Any] | None = None  # {"trials", "confidence", "looks"}: choose covert_margin for that check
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
        """Every field, in field order; ``warm_start`` only when given."""
        out = dataclasses.asdict(self)
        if self.warm_start is None:
            del out["warm_start"]
        return out


@dataclass(frozen=True)
class Variant:
    """Extra runs of a campaign: some schemes with scenario changes, a certified margin and/or a flight."""

    name: str
    schemes: tuple[str, ...]
    scenario: dict[str, Any]
    certify: bool  # covert_margin chosen for the campaign's [montecarlo] check (Campaign.certify_budget)
    flight: dict[str, Any] | None = None  # the [flight] settings its runs are flown with; None: not flown
    flight_ready: dict[str, Any] | None = None  # {"gust"}: planned as planner solve --flight-ready

    def as_dict(self, certify_budget: dict[str, Any] | None) -> dict[str, Any]:
        """The variant's identity, its certified margin given as the check it is chosen for."""
        out = {"name": self.name, "schemes": list(self.schemes), "scenario": self.scenario,
               "certify": certify_budget if self.certify else None}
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
        """SHA-256 of the campaign's meaning (:func:`verify.campaign.identity.campaign_hash`)."""
        return identity.campaign_hash(self)

    @cached_property
    def certify_budget(self) -> dict[str, Any] | None:
        """The check certified variants choose their margin for (None: no variant certifies)."""
        if self.montecarlo is None or not any(v.certify for v in self.variants):
            return None
        return identity.certify_budget(self.montecarlo)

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
        return [dict(list(combo) + row) for combo in itertools.product(*grid_axes) for row in zip_rows]

    def runs(self) -> list[RunSpec]:
        """Every run: points x schemes x seeds, then each variant's (raises :class:`CampaignError`
        on duplicates)."""
        return self._specs(self.certify_budget)

    def check_distinct(self) -> None:
        """Raise :class:`CampaignError` if two runs are the same configuration.

        Every certified run of a campaign shares one budget, so a stand-in for it tells the
        same duplicates without computing it (that needs the Monte-Carlo package).
        """
        self._specs({"certified": True})

    def _specs(self, certify_budget: dict[str, Any] | None) -> list[RunSpec]:
        specs: list[RunSpec] = []
        seen: dict[str, str] = {}
        for variant in (None, *self.variants):  # the main product first
            for point in self.points():
                scenario = {**self.base_scenario, **point, **(variant.scenario if variant is not None else {})}
                resolved = identity.scenario_identity(scenario)
                for scheme, seed in itertools.product(self.schemes if variant is None else variant.schemes, self.seeds):
                    spec = self._spec(len(specs), variant, point, scenario, resolved, scheme, seed,
                                      certify_budget)
                    if spec.run_id in seen:
                        raise CampaignError(f"{self.source}: [sweep]: runs '{seen[spec.run_id]}' and "
                                            f"'{spec.label}' are the same configuration (duplicate values)")
                    seen[spec.run_id] = spec.label
                    specs.append(spec)
        return specs

    def _spec(self, index: int, variant: Variant | None, point: dict[str, Any], scenario: dict[str, Any],
              resolved: Any, scheme: str, seed: int, certify_budget: dict[str, Any] | None) -> RunSpec:
        """One run of the main product (``variant`` None) or of a variant."""
        if variant is None:
            flight = self.flight if scheme in self.flight_schemes else None
            certify = flight_ready = None
        else:
            flight, flight_ready = variant.flight, variant.flight_ready
            certify = certify_budget if variant.certify else None
        planner = self.planner.model_dump()
        run_id = identity.run_id(resolved, scheme, seed, planner, self.montecarlo, flight, certify, flight_ready)
        return RunSpec(run_id=run_id, index=index, point=dict(point), scenario=scenario, scheme=scheme,
                       seed=seed, planner=planner, montecarlo=self.montecarlo, flight=flight,
                       variant=None if variant is None else variant.name, certify=certify,
                       flight_ready=flight_ready)


def _fmt(value: Any) -> str:
    """A swept value as a run label shows it: floats in %g, points as (x,y)."""
    if isinstance(value, (list, tuple)):
        return "(" + ",".join(_fmt(v) for v in value) + ")"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)
