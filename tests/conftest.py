"""Shared, session-scoped fixtures: plans are solved once per test session."""

from __future__ import annotations

import warnings

import pytest

from planner.scenario import DEFAULT, build_scenario
from planner.plan import solve_plan

warnings.filterwarnings("ignore", message="Solution may be inaccurate")

#: A small scenario (N = 20) for tests that need real plans but not the paper's N = 100.
SMALL = ("N1=10", "N2=10")
#: A vehicle acceleration limit (m/s²) below what :func:`sharp_turn_plan` needs.
SLOW_VEHICLE_ACCEL = 3.0


@pytest.fixture(scope="session")
def default_scenario():
    return DEFAULT


@pytest.fixture(scope="session")
def default_plans():
    """The three schemes on the paper's default scenario, solved once."""
    return {scheme: solve_plan(DEFAULT, scheme) for scheme in ("prop", "ben1", "ben2")}


@pytest.fixture(scope="session")
def small_scenario():
    return build_scenario(overrides=SMALL)


@pytest.fixture(scope="session")
def small_prop_plan(small_scenario):
    return solve_plan(small_scenario, "prop")


@pytest.fixture(scope="session")
def sharp_turn_plan(small_scenario):
    """Ben1 on the small scenario without the acceleration limit: phase 1 is a straight line and
    phase 2 zig-zags near D with turns of ~3.5 m/s², more than a 3 m/s² vehicle can fly
    (:data:`SLOW_VEHICLE_ACCEL`): the flight tests' unflyable plan."""
    return solve_plan(small_scenario.replace(a_max=None), "ben1")
