"""The flight-ready recipe: a plan that is decisive in the Monte Carlo and covert as flown.

A plan designed exactly at its covert bound is covert only at its planned positions and cannot be
shown covert by a finite Monte-Carlo check. The recipe (``python -m planner solve --flight-ready``)
is three scenario changes, each documented where it lives:

- the certification margin of :mod:`planner.certify` for a check of :data:`FLIGHT_READY_TRIALS`
  trials per slot (``--certify``), so that ``python -m linksim check`` decides PASS;
- the relay position error ``r_R`` (docs/model.md §13): the scenario's own if it sets one, else
  :data:`FLIGHT_READY_RELAY_ERROR`, so that every slot's guarantees hold anywhere within r_R of
  the planned waypoint, which a flight tracking within r_R then keeps;
- the scenario's ``wind`` (docs/model.md §14), so that the plan's energy is the energy flown.
"""

from __future__ import annotations

from planner.scenario import Scenario

#: Trials per slot of the Monte-Carlo check a flight-ready plan is certified for.
FLIGHT_READY_TRIALS = 1_000_000
#: Relay position error designed for when the scenario sets none, m: the mock autopilot tracks
#: the default plan offboard within about 4.3 m in calm air (README, flight tests), and a
#: flight check judges the flown path against r_R.
FLIGHT_READY_RELAY_ERROR = 5.0


def flight_ready_scenario(scenario: Scenario) -> Scenario:
    """``scenario`` with the flight-ready relay position error (its own r_R if it sets one)."""
    if scenario.r_R > 0:
        return scenario
    return scenario.replace(r_R=FLIGHT_READY_RELAY_ERROR)
