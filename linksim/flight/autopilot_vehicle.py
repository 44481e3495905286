"""The plan's vehicle as our mock autopilot takes it: V_max, the altitude H and the planner's
propulsion power.

:mod:`linksim.mock_autopilot` has no power formula and imports nothing from :mod:`planner`; this module
is where the two meet. :class:`Propulsion` is the planner's :func:`planner.model.propulsion_power`
as the vehicle's power model; :func:`mock_arguments` writes a scenario as the mock's command
line (``--v-max``, ``--takeoff-alt``, ``--propulsion MODEL,P0=...``), and
:func:`add_arguments` / :func:`vehicle_values` are the ``linksim autopilot`` options that read
those (and ``--scenario`` / ``--plan``) back into the planner's function, so the mock process
evaluates the formula where it lives. :func:`power_curve` samples the power for
:data:`linksim.mock_autopilot.power.DEFAULT_POWER`, the mock's default when it is given nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner.design import propulsion_constants
from planner.model import propulsion_power, propulsion_power_slope
from planner.scenario import DEFAULT

MODELS = ("exact", "paper")
CONSTANT_NAMES = ("P0", "P1", "U_tip", "v0", "d0", "rho", "s", "A")


@dataclass(frozen=True)
class Propulsion:
    """Which of the planner's propulsion models draws the battery, with its constants."""

    model: str = "exact"
    constants: dict = field(default_factory=lambda: propulsion_constants(DEFAULT))

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"propulsion model must be 'exact' or 'paper', got {self.model!r}")
        if sorted(self.constants) != sorted(CONSTANT_NAMES):
            raise ValueError(f"propulsion constants must be {', '.join(CONSTANT_NAMES)}, "
                             f"got {', '.join(self.constants)}")

    @classmethod
    def from_scenario(cls, scenario, model: str = "exact") -> "Propulsion":
        return cls(model=model, constants=propulsion_constants(scenario))

    def power(self, airspeed) -> np.ndarray:
        """Propulsion power, W, at horizontal air speeds ``airspeed`` (m/s)."""
        return propulsion_power(airspeed, self.model, **self.constants)

    def spec(self) -> str:
        """The ``--propulsion`` argument: ``MODEL,P0=...,P1=...`` (floats written exactly)."""
        return ",".join([self.model] + [f"{k}={float(self.constants[k])!r}" for k in CONSTANT_NAMES])

    @classmethod
    def parse(cls, text: str) -> "Propulsion":
        """The inverse of :meth:`spec` (ValueError with one line)."""
        model, *pairs = [p.strip() for p in str(text).split(",")]
        try:
            constants = {k.strip(): float(v) for k, v in (p.split("=", 1) for p in pairs)}
        except ValueError:
            raise ValueError(f"--propulsion '{text}': expected MODEL,NAME=NUMBER,...") from None
        return cls(model=model, constants=constants)


def power_curve(propulsion: Propulsion, step: float = 0.1, top: float = 100.0) -> dict:
    """Samples of the power and its slope every ``step`` m/s from 0 to ``top`` (the form of
    :class:`linksim.mock_autopilot.power.PowerCurve`)."""
    v = np.arange(0.0, top + step / 2, step)
    power = propulsion_power(v, propulsion.model, **propulsion.constants)
    slope = propulsion_power_slope(v, propulsion.model, **propulsion.constants)
    return {"name": f"{propulsion.model} rotary-wing power, sampled", "speeds": v.tolist(),
            "power_w": np.asarray(power, dtype=float).tolist(), "slope": np.asarray(slope, dtype=float).tolist()}


def mock_arguments(scenario) -> list[str]:
    """The mock's command-line arguments for a scenario's vehicle: V_max, H, propulsion."""
    return ["--v-max", repr(float(scenario.V_max)), "--takeoff-alt", repr(float(scenario.H)),
            "--propulsion", Propulsion.from_scenario(scenario).spec()]


def add_arguments(parser) -> None:
    """``linksim autopilot`` options that need the planner: where V_max, H and the power come from."""
    src = parser.add_mutually_exclusive_group()
    src.add_argument("--scenario", metavar="SCENARIO.toml",
                     help="take V_max, H and the propulsion constants from a planner scenario file")
    src.add_argument("--plan", metavar="PLAN.json", help="take them from a plan file's scenario")
    parser.add_argument("--propulsion", metavar="MODEL,P0=..,P1=..",
                        help="the propulsion model (exact or paper) and its constants P0, P1, U_tip, "
                             "v0, d0, rho, s, A (overrides the scenario's; default the paper's, exact)")


def vehicle_values(args) -> dict:
    """What the options of :func:`add_arguments` set: ``v_max``, ``takeoff_alt`` (m/s, m) and
    ``propulsion`` (a power model), each only when given."""
    scenario = None
    if args.scenario:
        from planner.scenario import build_scenario
        scenario = build_scenario(args.scenario)
    elif args.plan:
        from planner.plan import load_plan
        scenario = load_plan(args.plan, allow_edited=True).scenario  # a vehicle, not a verifier
    values = {}
    if scenario is not None:
        values = {"v_max": float(scenario.V_max), "takeoff_alt": float(scenario.H),
                  "propulsion": Propulsion.from_scenario(scenario)}
    if args.propulsion:
        values["propulsion"] = Propulsion.parse(args.propulsion)
    return values
