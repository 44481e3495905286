"""The flight-ready recipe: a plan that is decisive in the Monte Carlo and covert as flown.

A plan designed exactly at its covert bound is covert only at its planned positions and cannot be
shown covert by a finite Monte-Carlo check. The recipe (``python -m planner solve --flight-ready
[--gust S]``) changes the scenario in four ways, each documented where it lives:

- the certification margin of :mod:`planner.certify` for a check of :data:`FLIGHT_READY_TRIALS`
  trials per slot, so that ``python -m linksim check`` decides PASS;
- the relay position error ``r_R`` (docs/model.md §13): the scenario's own if it sets one, else
  what the vehicle was measured to track within (:data:`RECIPES`), so that every slot's
  guarantees hold anywhere within r_R of the planned waypoint, which a flight tracking within
  r_R then keeps;
- a planning acceleration below the vehicle's (the scenario's ``a_max``, PX4's 5 m/s² if it
  sets none), so that the vehicle keeps authority for the shaped reference and the gusts;
- the scenario's ``wind`` (docs/model.md §14) as it is, so that the plan's energy is the energy
  flown.
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.scenario import Scenario, ScenarioError

#: Trials per slot of the Monte-Carlo check a flight-ready plan is certified for.
FLIGHT_READY_TRIALS = 1_000_000
#: The vehicle's horizontal acceleration limit when the scenario sets no a_max, m/s² (PX4's
#: MPC_ACC_HOR_MAX default).
VEHICLE_ACCELERATION = 5.0


@dataclass(frozen=True)
class FlightRecipe:
    """What a flight in gusts up to ``gust_max`` (1-σ, m/s) needs: an acceleration reserve below
    the vehicle's limit (m/s²) and the relay position error to design for (m)."""

    gust_max: float
    acceleration_reserve: float
    relay_error: float


#: Measured on the mock autopilot, offboard, 5 m/s² vehicle (README, wind, gusts and
#: trackability): in calm air a plan at a_max = 4 is tracked within about a metre; in gusts of
#: 3 m/s a plan at a_max = 3 within 6-9 m, while with 1 m/s² of reserve or less the vehicle
#: loses the path (tens of metres).
RECIPES = (FlightRecipe(0.0, 1.0, 5.0), FlightRecipe(3.0, 2.0, 10.0))


def flight_recipe(gust: float = 0.0) -> FlightRecipe:
    """The measured recipe for gusts of ``gust`` m/s (1-σ); refused beyond what was measured."""
    if not gust >= 0:
        raise ScenarioError(f"--gust: must be a number >= 0 m/s, got {gust!r}")
    for recipe in RECIPES:
        if gust <= recipe.gust_max:
            return recipe
    raise ScenarioError(f"--gust: flight-ready plans are measured for gusts up to {RECIPES[-1].gust_max:g} m/s, "
                        f"got {gust:g} (set r_R and a_max yourself for stronger turbulence)")


def flight_ready_scenario(scenario: Scenario, gust: float = 0.0) -> Scenario:
    """``scenario`` made flight-ready for gusts of ``gust`` m/s: its own r_R if it sets one, else
    the recipe's; the planning acceleration the recipe's reserve below the vehicle's (the
    scenario's a_max, :data:`VEHICLE_ACCELERATION` if unlimited). Certification is the caller's
    (:mod:`planner.certify`), after this."""
    recipe = flight_recipe(gust)
    vehicle = scenario.a_max if scenario.a_max is not None else VEHICLE_ACCELERATION
    if vehicle <= recipe.acceleration_reserve:
        raise ScenarioError(f"a_max: the vehicle's {vehicle:g} m/s² leaves nothing after the "
                            f"{recipe.acceleration_reserve:g} m/s² a flight-ready plan keeps in reserve")
    return scenario.replace(r_R=scenario.r_R if scenario.r_R > 0 else recipe.relay_error,
                            a_max=vehicle - recipe.acceleration_reserve)
